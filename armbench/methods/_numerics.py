"""Numeric helpers of the methods' per-step code (``velocity``), which runs ~10⁸ times a benchmark.

The simulator asks every method for the velocities of a whole lockstep batch of K = 128 … 400
motions once per control step, so what ``velocity`` costs per call matters. The helpers here keep
the results of the plain numpy expressions they replace (to the last bits that can show) and avoid
what makes those expressions slow.
"""

from __future__ import annotations

import numpy as np

__all__ = ["EXP_FLOOR", "exp_floored", "ordered_sum"]

#: Exponents below this are raised to it before ``exp``. ``exp(−300) ≈ 5·10⁻¹³¹``: every weight
#: so raised enters a sum whose largest term is of order one (a softmax shifted by its maximum, or
#: basis functions of which the nearest is near 1), 10⁻¹¹⁵ below that sum's rounding, so no result
#: changes. Left alone, ``exp`` of such exponents underflows, and libm's underflow path costs two
#: to three times a normal ``exp``; most basis functions of DMP and ProMP underflow at any phase.
EXP_FLOOR = -300.0


def exp_floored(a: np.ndarray) -> np.ndarray:
    """``exp(max(a, EXP_FLOOR))``, written over ``a`` (pass a temporary, never an input array)."""
    np.maximum(a, EXP_FLOOR, out=a)
    return np.exp(a, out=a)


def ordered_sum(a: np.ndarray, axis: int) -> np.ndarray:
    """``a.sum(axis)`` added in index order, for ``axis`` 0 or 1 (of length at least 1).

    numpy's own order depends on the memory layout: it sums pairwise when the summed axis is the
    inner loop, which it becomes when the other axes have length 1 (a single query). Summing in
    a fixed order keeps a query's value independent of the batch it is asked in, to the bit.
    """
    part = (lambda k: a[k]) if axis == 0 else (lambda k: a[:, k])
    out = part(0).copy()
    for k in range(1, a.shape[axis]):
        out += part(k)
    return out
