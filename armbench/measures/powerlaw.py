"""Two-thirds power-law compliance (SPEC §6.1, paper §5.3.3), and the low-pass filter it shares.

The law: the speed along a drawn path follows its curvature as ``ds/dt = α κ^β`` with
``β ≈ −1/3``; in logs, ``log(ds/dt) = log α + β log κ``. A trajectory's compliance at a window
duration ``W_n`` is ``S(W_n)``, the mean ``R²`` of that linear regression over every window of
duration ``W_n`` (:func:`compliance_scores`); the ground truth ``S̄(W_n)`` comes from a shape's
demonstrations (:func:`powerlaw_reference`), and a reproduction scores
``F = mean_n [(S_repro(W_n) − S̄(W_n)) / S̄(W_n)]`` (:meth:`PowerLawReference.relative_change`).

Notation: ``t`` sample times [s]; ``x`` positions [mm]; ``v = ‖ẋ‖`` speed [mm/s];
``κ = |ẋÿ − ẏẍ| / v³`` curvature [1/mm]; ``W`` a window duration [s].
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import signal

from armbench.data import Trajectory

__all__ = [
    "COMPLIANCE_MIN",
    "FILTER_CUTOFF_HZ",
    "FILTER_ORDER",
    "FILTER_PAD_PERIODS",
    "WINDOWS",
    "PowerLawReference",
    "compliance_scores",
    "derivatives",
    "lowpass",
    "median",
    "percentile",
    "powerlaw_reference",
    "scores_from_derivatives",
]

#: Order of the zero-phase Butterworth low-pass filter (applied forwards and backwards, so the
#: effective magnitude response is that of order 8).
FILTER_ORDER = 4

#: Cut-off frequency of the low-pass filter [Hz].
FILTER_CUTOFF_HZ = 8.0

#: The filter's edge padding (an odd extension of the signal) spans this many cut-off periods, long
#: enough for the filter's start-up transient to die out before the signal begins. SciPy's default
#: (15 samples, 45 ms at LASA's sampling) is far too short at 8 Hz and rings at both ends.
FILTER_PAD_PERIODS = 3.0

#: The window durations ``W_n`` = 0.2, 0.3, ..., 2.0 [s], shape (19,).
WINDOWS = np.round(np.arange(2, 21) / 10.0, 10)
WINDOWS.setflags(write=False)

#: A demonstration complies with the law at ``W_n`` when ``S(W_n)`` reaches this (paper §5.3.3).
COMPLIANCE_MIN = 0.35

#: Part of the trimmed samples discarded for low curvature: those below this percentile.
CURVATURE_PERCENTILE = 30.0

#: The trim of the ends keeps the samples from the first to the last whose speed reaches this
#: fraction of the median speed.
SPEED_FRACTION = 0.5

#: Curvature below this is no curvature at all [1/mm] (a radius over 1 km): such samples are
#: discarded, so a straight line (whose computed curvature is rounding noise) scores NaN.
CURVATURE_MIN = 1e-6

#: Least number of samples a window needs for its regression to count.
WINDOW_MIN_SAMPLES = 3

#: Per-sample variance [log units²] below which log curvature or log speed "does not vary".
VARIANCE_MIN = 1e-8

#: Tolerance on sample times [s] when deciding which samples a window holds and whether it fits,
#: so that times on exact multiples of a window duration do not depend on rounding.
TIME_TOL = 1e-9


def median(a: np.ndarray) -> float:
    """``np.median`` of a 1-d array, the same value to the bit, from one partial sort.

    (``np.median`` and ``np.percentile`` cost 0.1–0.3 ms a call in Python overhead, three calls
    per trial; a test checks the equality on many sizes.)
    """
    n = a.size
    if n == 0 or not np.isfinite(a).all():
        return float(np.median(a))
    half = n // 2
    if n % 2:
        return float(np.partition(a, half)[half])
    part = np.partition(a, (half - 1, half))
    return float((part[half - 1] + part[half]) / 2)


def percentile(a: np.ndarray, q: float) -> float:
    """``np.percentile(a, q)`` (its default, linear method) of a finite 1-d array, to the bit.

    The virtual index ``(n − 1) q / 100`` between the order statistics ``lo`` and ``lo + 1``, and
    numpy's interpolation between them (from the upper one when the weight is ≥ ½).
    """
    n = a.size
    if n == 0 or not np.isfinite(a).all():
        return float(np.percentile(a, q))
    virtual = (n - 1) * (q / 100)
    lo = math.floor(virtual)
    if virtual >= n - 1:
        return float(a.max())
    part = np.partition(a, (lo, lo + 1))
    below, above = part[lo], part[lo + 1]
    gamma = virtual - lo
    diff = above - below
    return float(above - diff * (1 - gamma) if gamma >= 0.5 else below + diff * gamma)


@lru_cache(maxsize=64)
def _butter(fs: float) -> tuple[np.ndarray, np.ndarray]:
    """The filter's second-order sections (n_sections, 6) and their unit step state (n_sections, 2)."""
    sos = signal.butter(FILTER_ORDER, FILTER_CUTOFF_HZ, fs=fs, output="sos")
    return sos, signal.sosfilt_zi(sos)


def lowpass(t: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Zero-phase low-pass filter positions: Butterworth of order 4, cut-off 8 Hz, forwards-backwards.

    The same as ``scipy.signal.sosfiltfilt(sos, pos, axis=0, padlen=padlen)`` with
    ``sos = butter(4, 8, fs=fs, output="sos")``, ``fs = 1 / median(diff(t))``: the signal is padded
    at both ends by an odd extension of ``padlen`` samples, :data:`FILTER_PAD_PERIODS` cut-off
    periods. (Written out so that the filter's initial state, which SciPy solves for on every
    call, is computed once per sampling rate.) A signal too short for that padding, or sampled too
    slowly to hold anything above the cut-off, is returned unfiltered.

    Args:
        t: sample times, shape (N,) [s].
        pos: positions, shape (N, 2) [mm].

    Returns:
        The filtered positions, shape (N, 2) [mm] (a new array).
    """
    x = np.array(pos, dtype=float).T  # (2, N)
    fs = 1.0 / median(t[1:] - t[:-1])
    pad = math.ceil(FILTER_PAD_PERIODS * fs / FILTER_CUTOFF_HZ)
    if fs <= 2.0 * FILTER_CUTOFF_HZ or x.shape[1] <= pad:
        return x.T
    sos, zi = _butter(fs)
    zi = zi[:, None, :]  # (n_sections, 1, 2)
    first, last = x[:, :1], x[:, -1:]
    ext = np.concatenate(
        (2.0 * first - x[:, pad:0:-1], x, 2.0 * last - x[:, -2 : -pad - 2 : -1]), axis=1
    )  # (2, N + 2 pad)
    y, _ = signal.sosfilt(sos, ext, zi=zi * ext[:, :1])
    y, _ = signal.sosfilt(sos, y[:, ::-1], zi=zi * y[:, -1:])
    return y[:, -pad - 1 : pad - 1 : -1].T


def derivatives(t: np.ndarray, pos: np.ndarray, order: int) -> list[np.ndarray]:
    """Time derivatives of the low-pass filtered positions, by repeated ``np.gradient``.

    ``np.gradient`` takes the time stamps and is second-order accurate at the ends too
    (``edge_order=2``; first order for fewer than 3 samples).

    Args:
        t: sample times, shape (N,) [s].
        pos: positions, shape (N, 2) [mm].
        order: how many derivatives.

    Returns:
        ``[ẋ, ẍ, ...]``, ``order`` arrays of shape (N, 2) [mm/s^k].
    """
    edge_order = 2 if len(t) >= 3 else 1
    out, x = [], lowpass(t, pos)
    for _ in range(order):
        x = np.gradient(x, t, axis=0, edge_order=edge_order)
        out.append(x)
    return out


def compliance_scores(traj: Trajectory) -> np.ndarray:
    """``S(W_n)`` for every window duration of :data:`WINDOWS` (SPEC §6.1 steps 1–4).

    1. Low-pass filter (:func:`lowpass`); speed ``v`` and curvature ``κ`` from the filtered
       derivatives (:func:`derivatives`).
    2. Keep the samples from the first to the last whose speed reaches half the median speed.
    3. Of those, discard the samples whose curvature is below its 30th percentile (``np.percentile``
       over the trimmed samples with a finite curvature), and those with zero speed or a curvature
       below :data:`CURVATURE_MIN`.
    4. For each ``W``: a window starts at every kept sample ``t_i`` that leaves room for it before
       the last trimmed sample ``t_b`` (``t_i + W ≤ t_b``), and holds the kept samples with
       ``t_i ≤ t_j < t_i + W`` (both with tolerance :data:`TIME_TOL`). Its ``R²`` is that of the
       least-squares line of ``log v`` on ``log κ``: ``s_xy² / (s_xx s_yy)``. A window with fewer
       than 3 samples, or whose log curvature does not vary (per-sample variance below
       :data:`VARIANCE_MIN`), has no ``R²`` and is left out; one whose log speed does not vary
       while its curvature does scores ``R² = 0``, since the speed does not follow the curvature
       at all. ``S(W)`` is the mean over the windows that have an ``R²``.

    Our reading: the paper does not say how a window runs over the non-contiguous kept samples,
    nor what a window with constant speed scores; the choices above are ours.

    Args:
        traj: the trajectory.

    Returns:
        ``S(W_n)``, shape (19,); NaN where no window of that duration fits or none has an ``R²``.
    """
    vel, acc = derivatives(traj.t, traj.pos, 2)
    return scores_from_derivatives(traj.t, vel, acc)


def scores_from_derivatives(t: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """:func:`compliance_scores` from the filtered derivatives (:func:`derivatives`).

    Args:
        t: sample times, shape (N,) [s].
        vel: filtered velocities, shape (N, 2) [mm/s].
        acc: filtered accelerations, shape (N, 2) [mm/s²].

    Returns:
        ``S(W_n)``, shape (19,).
    """
    scores = np.full(WINDOWS.size, np.nan)
    speed = np.hypot(vel[:, 0], vel[:, 1])  # (N,)
    moving = np.flatnonzero(speed >= SPEED_FRACTION * median(speed))
    if moving.size == 0:
        return scores
    a, b = moving[0], moving[-1] + 1
    t, speed, vel, acc = t[a:b], speed[a:b], vel[a:b], acc[a:b]
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.abs(vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]) / speed**3
    finite = np.isfinite(kappa) & (speed > 0)
    if not finite.any():
        return scores
    low = percentile(kappa[finite], CURVATURE_PERCENTILE)
    keep = finite & (kappa >= low) & (kappa > CURVATURE_MIN)
    n = int(keep.sum())
    if n < WINDOW_MIN_SAMPLES:
        return scores
    tk = t[keep]  # (n,)
    x = np.log(kappa[keep])
    y = np.log(speed[keep])
    x -= x.mean()  # centring keeps the running sums, and the cancellations below, small
    y -= y.mean()
    # Running sums of x, y, x², xy, y² give every window's sums by one difference; with k samples,
    # k²·var(x) = k Σx² − (Σx)², k²·cov(x, y) = k Σxy − Σx Σy, and R² = cov² / (var(x) var(y)).
    sums = np.zeros((5, n + 1))
    np.cumsum(np.stack((x, y, x * x, x * y, y * y)), axis=1, out=sums[:, 1:])
    stop = np.searchsorted(tk, tk + (WINDOWS[:, None] - TIME_TOL))  # (19, n), exclusive
    k = (stop - np.arange(n)).astype(float)  # samples in each window, (19, n)
    sx, sy, sxx, sxy, syy = (row[stop] - row[:-1] for row in sums)  # (19, n) each
    var_x = k * sxx - sx * sx
    var_y = k * syy - sy * sy
    cov = k * sxy - sx * sy
    floor = VARIANCE_MIN * k * k
    fits = tk + WINDOWS[:, None] <= t[-1] + TIME_TOL  # (19, n)
    has_r2 = fits & (k >= WINDOW_MIN_SAMPLES) & (var_x > floor)
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = np.where(var_y > floor, np.minimum(cov * cov / (var_x * var_y), 1.0), 0.0)
    windows = has_r2.sum(axis=1)  # (19,)
    defined = windows > 0
    scores[defined] = np.where(has_r2, r2, 0.0).sum(axis=1)[defined] / windows[defined]
    return scores


@dataclass(frozen=True, eq=False)
class PowerLawReference:
    """The ground-truth compliance of a shape's demonstrations (SPEC §6.1 step 5).

    Attributes:
        windows: the window durations ``W_n``, shape (19,) [s].
        demo_scores: ``S_demo_j(W_n)``, shape (n_demos, 19); NaN where undefined.
        mean: ``S̄(W_n)``, the mean over the demonstrations that comply at ``W_n``, shape (19,);
            NaN where none complies.
        ground_truth: the ground-truth durations, where ``S̄`` is defined, shape (19,) bool.
    """

    windows: np.ndarray
    demo_scores: np.ndarray
    mean: np.ndarray
    ground_truth: np.ndarray

    @property
    def defined(self) -> bool:
        """Whether any duration complies; if not, the power-law measure is NaN for the shape."""
        return bool(self.ground_truth.any())

    def relative_change(self, scores: np.ndarray) -> float:
        """``F = mean_n [(S(W_n) − S̄(W_n)) / S̄(W_n)]`` over the ground-truth durations (step 6).

        Our reading: durations where the reproduction's own ``S(W_n)`` is undefined (it is too
        short for the window, say) are left out of the mean.

        Args:
            scores: ``S(W_n)`` of a reproduction, shape (19,) (:func:`compliance_scores`).

        Returns:
            ``F``; NaN where no ground-truth duration has a reproduction score.
        """
        use = self.ground_truth & np.isfinite(scores)
        if not use.any():
            return math.nan
        return float(np.mean((scores[use] - self.mean[use]) / self.mean[use]))


def powerlaw_reference(demos: Iterable[Trajectory]) -> PowerLawReference:
    """The ground truth ``S̄(W_n)`` of a set of demonstrations (SPEC §6.1 step 5).

    Per demonstration, the durations where ``S_demo_j(W_n) < 0.35`` (or undefined) are discarded;
    ``S̄(W_n)`` is the mean of the remaining scores, defined wherever at least one demonstration
    complies. Our reading of the paper's eqs. 11–12.

    Args:
        demos: the demonstrations of one shape (``shape.demos``).

    Returns:
        The reference; compute it once per shape and pass it to every trial's ``power_law``.
    """
    demo_scores = np.array([compliance_scores(d) for d in demos]).reshape(-1, WINDOWS.size)
    with np.errstate(invalid="ignore"):
        complies = demo_scores >= COMPLIANCE_MIN  # NaN compares False
    counts = complies.sum(axis=0)
    ground_truth = counts > 0
    mean = np.full(WINDOWS.size, np.nan)
    total = np.where(complies, demo_scores, 0.0).sum(axis=0)
    mean[ground_truth] = total[ground_truth] / counts[ground_truth]
    for a in (demo_scores, mean, ground_truth):
        a.setflags(write=False)
    return PowerLawReference(WINDOWS, demo_scores, mean, ground_truth)
