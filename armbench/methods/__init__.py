"""Motion generators: the contract, the registry, and the reference methods (SPEC §3, §8)."""

from armbench.methods import linear  # noqa: F401  (registers; linear first)
from armbench.methods import nivf  # noqa: F401, I001
from armbench.methods.base import (
    Method,
    MethodLike,
    get_method,
    list_methods,
    load_method,
    make_method,
    method_name,
    register,
)

__all__ = [
    "Method",
    "MethodLike",
    "get_method",
    "list_methods",
    "load_method",
    "make_method",
    "method_name",
    "register",
]
