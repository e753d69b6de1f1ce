"""Measures beyond the paper, for comparison with other LASA work (SPEC §6.2).

- ``dtw``: dynamic-time-warping distance between the paths, per sample [mm].
- ``frechet``: discrete Fréchet distance between the paths [mm].
- ``swept_area``: the area swept between the time-aligned demonstration and reproduction [mm²].
- ``reached``: whether the motion ended within 1 mm of the target (1.0 or 0.0).

The path distances compare the two paths resampled uniformly in arc length to ``M_LITERATURE``
points, with the Euclidean ground distance; one dynamic programme over the cost matrix gives both.
"""

from __future__ import annotations

import numpy as np

from armbench.data import Trajectory
from armbench.measures.core import REACH_MM, resample_arclength, resample_time, target_error

__all__ = [
    "M_LITERATURE",
    "area_between",
    "dtw",
    "dtw_distance",
    "frechet",
    "frechet_distance",
    "path_distances",
    "reached",
    "swept_area",
]

#: Number of arc-length samples of each path for the DTW and Fréchet distances.
M_LITERATURE = 100


def _skewed_costs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean costs ``‖a_i − b_j‖`` by anti-diagonal: ``out[d, i] = c[i, d − i]``, inf off the matrix.

    Args:
        a: shape (n, 2); b: shape (m, 2).

    Returns:
        Shape (n + m − 1, n).
    """
    n, m = len(a), len(b)
    dx = a[:, None, 0] - b[None, :, 0]  # (n, m)
    dy = a[:, None, 1] - b[None, :, 1]
    # Row i of the cost matrix is written shifted right by i into an (n, n + m) array of inf: lay
    # the rows out with a stride of n + m + 1, then read the buffer back with a stride of n + m.
    flat = np.full(n * (n + m + 1), np.inf)
    np.sqrt(dx * dx + dy * dy, out=flat.reshape(n, n + m + 1)[:, :m])
    return flat[: n * (n + m)].reshape(n, n + m)[:, : n + m - 1].T.copy()


def path_distances(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """The DTW and discrete Fréchet distances of two sampled paths, from one dynamic programme.

    Over the Euclidean cost matrix ``c[i, j] = ‖a_i − b_j‖``, with ``min3`` the least of the
    predecessors (i−1, j−1), (i−1, j), (i, j−1)::

        dtw[i, j]     = c[i, j] + min3(dtw)            (accumulated cost)
        frechet[i, j] = max(c[i, j], min3(frechet))    (bottleneck cost)

    from ``c[0, 0]`` at (0, 0). Each anti-diagonal depends only on the two before it, so each is
    one vectorized step.

    Args:
        a: shape (n, 2) [mm]; b: shape (m, 2) [mm].

    Returns:
        ``(dtw[n−1, m−1] / n, frechet[n−1, m−1])`` [mm]: :func:`dtw_distance` and
        :func:`frechet_distance`.
    """
    n, m = len(a), len(b)
    costs = _skewed_costs(a, b)  # (n+m-1, n)
    # table[d + 2, :, i + 1] holds anti-diagonal d, row i, for (dtw, frechet); the column i = −1
    # and the two rows before the first anti-diagonal are inf, but for the start (0, 0) of the path.
    table = np.full((n + m + 1, 2, n + 1), np.inf)
    table[0, :, 0] = 0.0
    left, right = table[:, :, :-1], table[:, :, 1:]  # predecessors at row i − 1, and at row i
    best = np.empty((2, n))
    dtw_best, frechet_best = best
    steps = zip(costs, left[:-2], left[1:-1], right[1:-1], right[2:, 0], right[2:, 1], strict=True)
    for cost, before, prev, prev_same, dtw_row, frechet_row in steps:
        np.minimum(before, prev, out=best)  # (i−1, j−1), (i−1, j)
        np.minimum(best, prev_same, out=best)  # (i, j−1)
        np.add(cost, dtw_best, out=dtw_row)
        np.maximum(cost, frechet_best, out=frechet_row)
    return float(table[-1, 0, n]) / n, float(table[-1, 1, n])


def dtw_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Dynamic-time-warping distance between two sampled paths, per sample of the first [mm].

    The accumulated Euclidean cost of the cheapest monotone alignment of the samples (steps
    (1, 0), (0, 1), (1, 1); both ends matched), divided by ``len(a)``.

    Args:
        a: shape (n, 2) [mm]; b: shape (m, 2) [mm].
    """
    return path_distances(a, b)[0]


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Discrete Fréchet distance between two sampled paths [mm] (Eiter & Mannila 1994).

    The least, over monotone couplings of the samples that match both ends, of the largest
    Euclidean distance between coupled samples.

    Args:
        a: shape (n, 2) [mm]; b: shape (m, 2) [mm].
    """
    return path_distances(a, b)[1]


def area_between(a: np.ndarray, b: np.ndarray) -> float:
    """Area swept between two corresponding sample sequences [mm²].

    The sum over ``i`` of the areas of the quadrilaterals ``a_i, a_{i+1}, b_{i+1}, b_i`` (shoelace
    formula, as MATLAB's ``polyarea``). Where the two paths cross between two samples the
    quadrilateral is self-intersecting and the formula gives the difference of its two lobes.

    Args:
        a: shape (m, 2) [mm]; b: shape (m, 2) [mm].
    """
    p = b[1:] - a[:-1]  # a_i -> b_{i+1}, (m-1, 2)
    q = b[:-1] - a[1:]  # a_{i+1} -> b_i
    return 0.5 * float(np.abs(p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]).sum())


def dtw(demo: Trajectory, repro: Trajectory) -> float:
    """DTW distance between the paths, per sample [mm] (SPEC §6.2).

    :func:`dtw_distance` of both paths resampled uniformly in arc length to ``M_LITERATURE`` = 100
    points: the accumulated cost of the optimal alignment divided by 100.
    """
    return dtw_distance(
        resample_arclength(demo.pos, M_LITERATURE), resample_arclength(repro.pos, M_LITERATURE)
    )


def frechet(demo: Trajectory, repro: Trajectory) -> float:
    """Discrete Fréchet distance between the paths [mm] (SPEC §6.2).

    :func:`frechet_distance` of both paths resampled uniformly in arc length to ``M_LITERATURE`` =
    100 points.
    """
    return frechet_distance(
        resample_arclength(demo.pos, M_LITERATURE), resample_arclength(repro.pos, M_LITERATURE)
    )


def swept_area(demo: Trajectory, repro: Trajectory) -> float:
    """Swept error area between the time-aligned demonstration and reproduction [mm²] (SPEC §6.2).

    :func:`area_between` of both trajectories resampled uniformly in their own time to ``M`` =
    1000 samples (time-normalized), sample ``i`` of one corresponding to sample ``i`` of the other.
    """
    return area_between(resample_time(demo).pos, resample_time(repro).pos)


def reached(demo: Trajectory, repro: Trajectory, *, target: np.ndarray | None = None) -> float:
    """Whether the motion ended within 1 mm of the target: 1.0 or 0.0 (SPEC §6.2).

    Args:
        demo: the demonstration.
        repro: the realized trajectory.
        target: the target [mm]; default the demonstration's last point (as :func:`target_error`).
    """
    return float(target_error(demo, repro, target=target) <= REACH_MM)
