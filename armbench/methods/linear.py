"""The linear attractor baseline: ``v = −k (x − target)`` (SPEC §8).

It ignores the demonstrations' shape and goes straight to the target; every learned method should
follow the demonstrations better. Globally exponentially stable at the target.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from armbench.data import Shape
from armbench.methods.base import Method, Positive, register


@register("linear")
class Linear(Method):
    """Linear attractor.

    Args:
        gain: ``k`` [1/s]; ``None`` (the default) sets it from the demonstrations so that the
            attractor covers the mean start distance ``d₀`` down to 1 mm in the mean demonstration
            duration ``τ``: ``k = ln(d₀ / 1 mm) / τ``. The motion then lasts about as long as
            the demonstrations and ends within the benchmark's 1 mm tolerance.
    """

    state_keys = ("k",)
    bounds: ClassVar[dict[str, Positive]] = {"gain": Positive()}

    def __init__(self, gain: float | None = None) -> None:
        self._store_hyperparameters(locals())
        self.k = float(gain) if gain is not None else float("nan")

    def fit(self, shape: Shape) -> Linear:
        if self.gain is not None:
            self.k = float(self.gain)
            return self
        d0 = float(np.mean([np.linalg.norm(d.start - shape.target) for d in shape.demos]))
        self.k = max(np.log(max(d0, 2.0)), 1.0) / shape.mean_duration
        return self

    def velocity(self, x: np.ndarray, target: np.ndarray, t: float) -> np.ndarray:
        return -self.k * (x - target)
