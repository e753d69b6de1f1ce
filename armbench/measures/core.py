"""The ten measures of the benchmark (SPEC §6, paper §5 and Table 1), and ``evaluate``.

Every measure is a pure function ``fn(demo, repro, **context) -> float`` named by its key: ``demo``
is the reference demonstration, ``repro`` the realized trajectory, and the context carries what a
trajectory does not (the target, the perturbed interval, the call times, the shape's
demonstrations). A measure that is undefined for its input returns NaN; none raises on a valid
:class:`~armbench.data.Trajectory`.

Preprocessing (SPEC §6): *time-normalized* comparisons resample both trajectories uniformly in
their own time to ``M`` samples (:func:`resample_time`); *path* comparisons resample both uniformly
in arc length to ``M`` samples (:func:`resample_arclength`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Literal, NamedTuple

import numpy as np

from armbench.data import Trajectory
from armbench.errors import ConfigError
from armbench.measures import powerlaw
from armbench.measures.powerlaw import PowerLawReference, powerlaw_reference

__all__ = [
    "EXTRA_KEYS",
    "JERK_MARGIN",
    "MEASURES",
    "MEASURE_KEYS",
    "REACH_MM",
    "M",
    "MeasureInfo",
    "compute_ms",
    "duration_error",
    "evaluate",
    "evaluate_many",
    "jerk",
    "path_rmse",
    "power_law",
    "resample_arclength",
    "resample_time",
    "speed_r2",
    "target_error",
    "target_velocity",
    "trajectory_r2",
    "velocity_rmse",
]

#: Number of samples of the resampled trajectories (SPEC §6).
M = 1000

#: The jerk leaves out this long after the end of a perturbation as well [s] (SPEC §6).
JERK_MARGIN = 0.1

#: A motion within this distance of its target has reached it [mm] (SPEC §4.3, Table 1).
REACH_MM = 1.0

#: An ``R²`` whose reference varies less than this, relative to its mean square, is undefined:
#: a standard deviation below 1e-10 of the RMS is rounding noise, not variation.
_ZERO_VARIANCE = 1e-20


class MeasureInfo(NamedTuple):
    """What a measure is (SPEC §6 Table 1).

    Attributes:
        key: the key results are stored under, and the name of the measure's function.
        label: the paper's label.
        unit: the unit of the value ("" when it has none).
        better: "lower" or "higher".
        threshold: the optimal threshold (SPEC §7 standardized scores), or None where there is none;
            ``power_law``'s 0.0 stands for "> 0".
        scope: "global" (the whole motion) or "local" (its end).
        description: one line on what it measures.
    """

    key: str
    label: str
    unit: str
    better: Literal["lower", "higher"]
    threshold: float | None
    scope: Literal["global", "local"]
    description: str


# fmt: off
_INFOS = (
    MeasureInfo("path_rmse", "trajectory-position-error", "mm", "lower", None, "global",
                "RMSE between the arc-length-resampled paths"),
    MeasureInfo("target_error", "target-position-error", "mm", "lower", REACH_MM, "local",
                "distance from the last realized position to the target"),
    MeasureInfo("velocity_rmse", "trajectory-velocity-error", "mm/s", "lower", None, "global",
                "RMSE between the time-normalized velocity profiles"),
    MeasureInfo("speed_r2", "R2-speed", "", "higher", 0.80, "global",
                "R² of the time-normalized speed profile against the demonstration's"),
    MeasureInfo("target_velocity", "target-velocity-error", "mm/s", "lower", None, "local",
                "speed at the last realized sample"),
    MeasureInfo("duration_error", "normalizedFinalTime", "", "lower", 0.1, "global",
                "|1 − t_repro / t_demo|, the relative error of the movement duration"),
    MeasureInfo("trajectory_r2", "R2", "", "higher", 0.95, "global",
                "R² of the time-normalized positions against the demonstration's"),
    MeasureInfo("power_law", "PL-R2", "", "higher", 0.0, "global",
                "relative change of two-thirds power-law compliance from the demonstrations'"),
    MeasureInfo("jerk", "mean-jerk", "mm/s³", "lower", None, "global",
                "RMS third time derivative of the filtered path, perturbed part left out"),
    MeasureInfo("compute_ms", "MeanComputationTime", "ms", "lower", None, "global",
                "mean wall time of a velocity query, per state"),
    MeasureInfo("dtw", "DTW", "mm", "lower", None, "global",
                "dynamic-time-warping distance between the paths, per sample"),
    MeasureInfo("frechet", "Frechet", "mm", "lower", None, "global",
                "discrete Fréchet distance between the paths"),
    MeasureInfo("swept_area", "swept-error-area", "mm²", "lower", None, "global",
                "area swept between the time-aligned demonstration and reproduction"),
    MeasureInfo("reached", "target-reached", "", "higher", None, "local",
                "1 if the motion ended within 1 mm of the target, else 0"),
)
# fmt: on

#: Every measure, keyed by its key: the ten of the paper in SPEC order, then the extras (§6.2).
MEASURES: dict[str, MeasureInfo] = {info.key: info for info in _INFOS}

#: The ten measures of the paper, in SPEC order.
MEASURE_KEYS: tuple[str, ...] = tuple(MEASURES)[:10]

#: The measures beyond the paper (SPEC §6.2), in order.
EXTRA_KEYS: tuple[str, ...] = tuple(MEASURES)[10:]


# -- resampling ----------------------------------------------------------------------------------


def resample_time(traj: Trajectory, m: int = M) -> Trajectory:
    """Resample uniformly in the trajectory's own time, by linear interpolation (SPEC §6).

    Args:
        traj: the trajectory.
        m: the number of samples.

    Returns:
        ``m`` samples from the first to the last time, both included; positions [mm] and the
        recorded velocities [mm/s] interpolated alike.
    """
    return Trajectory(*_time_samples(traj, _check_count(m)))


def resample_arclength(pos: np.ndarray, m: int = M) -> np.ndarray:
    """Resample a path uniformly in arc length, by linear interpolation (SPEC §6).

    Args:
        pos: the path, shape (N, 2) [mm].
        m: the number of samples.

    Returns:
        ``m`` points from the first to the last, both included, equally spaced along the polyline
        through ``pos``, shape (m, 2) [mm]; ``m`` copies of the point for a path of zero length.
    """
    return _at_arclength(*_arclength(np.asarray(pos, dtype=float)), _check_count(m))


def _check_count(m: int) -> int:
    if m < 2:
        raise ConfigError(f"a resampled trajectory needs at least 2 samples (both ends), got m={m}")
    return m


def _grid(start: float, stop: float, m: int) -> np.ndarray:
    """``np.linspace(start, stop, m)``, without its overhead, (m,)."""
    grid = start + (stop - start) * _unit(m)
    grid[-1] = stop
    return grid


@lru_cache(maxsize=8)
def _unit(m: int) -> np.ndarray:
    unit = np.linspace(0.0, 1.0, m)
    unit.setflags(write=False)
    return unit


def _interp(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``np.interp`` of each column of ``fp`` (N, 2) at ``x`` (m,) -> (m, 2)."""
    return np.column_stack((np.interp(x, xp, fp[:, 0]), np.interp(x, xp, fp[:, 1])))


def _time_samples(traj: Trajectory, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (m,), positions (m, 2) and velocities (m, 2) uniform in the trajectory's time."""
    t = _grid(traj.t[0], traj.t[-1], m)
    return t, _interp(t, traj.t, traj.pos), _interp(t, traj.t, traj.vel)


def _arclength(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length (K,) [mm] at the points (K, 2) of a path, repeated points dropped.

    Dropping them keeps the arc length strictly increasing; they add no length.
    """
    d = pos[1:] - pos[:-1]
    step = np.sqrt(np.einsum("ij,ij->i", d, d))  # (N-1,)
    moves = step > 0
    return np.concatenate(([0.0], np.cumsum(step[moves]))), pos[np.concatenate(([True], moves))]


def _at_arclength(s: np.ndarray, points: np.ndarray, m: int) -> np.ndarray:
    """``m`` points (m, 2) equally spaced in arc length along ``points`` (K, 2) at lengths ``s``."""
    if s[-1] == 0:
        return np.repeat(points[:1], m, axis=0)
    return _interp(_grid(0.0, s[-1], m), s, points)


# -- kernels on arrays ---------------------------------------------------------------------------


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    """``sqrt(mean_i ‖a_i − b_i‖²)`` of two (m, 2) arrays."""
    d = a - b
    return math.sqrt(float(np.einsum("ij,ij->", d, d)) / len(d))


def _r2(ref: np.ndarray, est: np.ndarray) -> float:
    """``1 − Σ‖ref − est‖² / Σ‖ref − mean ref‖²`` of (m,) or (m, k) arrays; NaN if ref is constant."""
    total = float(np.sum((ref - ref.mean(axis=0)) ** 2))
    if not total > _ZERO_VARIANCE * float(np.sum(ref**2)):
        return math.nan
    return 1.0 - float(np.sum((ref - est) ** 2)) / total


def _speed(vel: np.ndarray) -> np.ndarray:
    """‖v‖ (m,) of velocities (m, 2)."""
    return np.sqrt(np.einsum("ij,ij->i", vel, vel))


def _jerk_rms(t: np.ndarray, third: np.ndarray, excluded: tuple[float, float] | None) -> float:
    """RMS of the third derivative (N, 2) over the samples outside ``excluded`` (+ margin)."""
    sq = np.einsum("ij,ij->i", third, third)  # (N,)
    if excluded is not None:
        since = t - t[0]
        t0, t1 = excluded
        sq = sq[(since < t0) | (since > t1 + JERK_MARGIN)]
    return math.sqrt(float(sq.mean())) if sq.size else math.nan


# -- the ten measures ----------------------------------------------------------------------------


def path_rmse(demo: Trajectory, repro: Trajectory) -> float:
    """Trajectory-position error: RMSE between the arc-length-resampled paths [mm].

    ``sqrt(mean_i ‖x_demo(i) − x_repro(i)‖²)`` over ``M`` samples (SPEC §6 #1).
    """
    return _rmse(resample_arclength(demo.pos), resample_arclength(repro.pos))


def target_error(demo: Trajectory, repro: Trajectory, *, target: np.ndarray | None = None) -> float:
    """Target-position error: distance from the last realized position to the target [mm].

    Args:
        demo: the demonstration.
        repro: the realized trajectory.
        target: the target, shape (2,) [mm] (its final position, for ``moving-target``);
            default the demonstration's last point.
    """
    goal = demo.end if target is None else np.asarray(target, dtype=float)
    return math.hypot(*(repro.end - goal))


def velocity_rmse(demo: Trajectory, repro: Trajectory) -> float:
    """Trajectory-velocity error: RMSE between the time-normalized velocity profiles [mm/s].

    Both recorded velocity profiles are resampled uniformly in their own time to ``M`` samples
    (SPEC §6 #3): ``sqrt(mean_i ‖v_demo(i) − v_repro(i)‖²)``.
    """
    return _rmse(_time_samples(demo, M)[2], _time_samples(repro, M)[2])


def speed_r2(demo: Trajectory, repro: Trajectory) -> float:
    """R²-speed of the time-normalized speed profiles (SPEC §6 #4).

    ``1 − Σ(‖v_demo‖ − ‖v_repro‖)² / Σ(‖v_demo‖ − mean ‖v_demo‖)²`` over ``M`` samples; NaN where
    the demonstration's speed does not vary.
    """
    return _r2(_speed(_time_samples(demo, M)[2]), _speed(_time_samples(repro, M)[2]))


def target_velocity(demo: Trajectory, repro: Trajectory) -> float:
    """Target-velocity error: the norm of the last realized velocity [mm/s] (SPEC §6 #5)."""
    return math.hypot(*repro.vel[-1])


def duration_error(demo: Trajectory, repro: Trajectory) -> float:
    """Normalized final time: ``|1 − t_repro / t_demo|`` with the movement durations (SPEC §6 #6).

    The durations are the trajectories' :attr:`~armbench.data.Trajectory.duration`: the simulator
    ends the realized trajectory when the motion ends (SPEC §4.3).
    """
    return abs(1.0 - repro.duration / demo.duration)


def trajectory_r2(demo: Trajectory, repro: Trajectory) -> float:
    """R² of the time-normalized positions (SPEC §6 #7, paper eq. 7).

    ``1 − Σ‖x_demo − x_repro‖² / Σ‖x_demo − mean x_demo‖²`` over ``M`` samples; NaN where the
    demonstration does not move.
    """
    return _r2(_time_samples(demo, M)[1], _time_samples(repro, M)[1])


def power_law(
    demo: Trajectory,
    repro: Trajectory,
    *,
    demos: Sequence[Trajectory] | None = None,
    reference: PowerLawReference | None = None,
) -> float:
    """PL-R2: change in two-thirds power-law compliance relative to the demonstrations (SPEC §6.1).

    ``F = mean_n [(S_repro(W_n) − S̄(W_n)) / S̄(W_n)]`` over the ground-truth window durations; see
    :mod:`armbench.measures.powerlaw` for ``S`` and ``S̄``.

    Args:
        demo: the demonstration (the ground truth when neither ``demos`` nor ``reference`` is given).
        repro: the realized trajectory.
        demos: all demonstrations of the shape, for the ground truth ``S̄``.
        reference: the ground truth computed once (:func:`powerlaw_reference`); wins over ``demos``.

    Returns:
        ``F`` (dimensionless, > 0 complies at least as well as the demonstrations); NaN where no
        window duration complies (a straight line).
    """
    if reference is None:
        reference = powerlaw_reference([demo] if demos is None else demos)
    return reference.relative_change(powerlaw.compliance_scores(repro))


def jerk(
    demo: Trajectory, repro: Trajectory, *, excluded: tuple[float, float] | None = None
) -> float:
    """Mean jerk: RMS of the third time derivative of the realized trajectory [mm/s³].

    ``sqrt(mean ‖d³x/dt³‖²)`` over the samples kept (SPEC §6 #9; with uniform samples the mean is
    the time integral over the duration). The derivatives are those of the low-pass filtered
    positions (:func:`armbench.measures.powerlaw.derivatives`), as for the power law.

    Our reading (SPEC §6): the perturbed part is left out as the samples from ``t0`` to
    ``t1 + JERK_MARGIN`` (0.1 s), times counted from the motion's start, both ends included.

    Args:
        demo: the demonstration (unused: the jerk is the reproduction's own).
        repro: the realized trajectory.
        excluded: the perturbation interval ``(t0, t1)`` [s] since the motion's start:
            ``(t_p, t_p + T_p)`` for a push, ``(t_p, t_p + τ_d)`` for the interval scenarios;
            None for no perturbation.

    Returns:
        The RMS jerk; NaN if every sample is left out.
    """
    third = powerlaw.derivatives(repro.t, repro.pos, 3)[-1]
    return _jerk_rms(repro.t, third, excluded)


def compute_ms(
    demo: Trajectory, repro: Trajectory, *, call_ms: Sequence[float] | np.ndarray | None = None
) -> float:
    """Mean computation time: the mean wall time of a ``velocity`` call per state [ms] (SPEC §3).

    Args:
        demo: the demonstration (unused).
        repro: the realized trajectory (unused).
        call_ms: the time of every ``velocity`` call divided by its batch size K [ms].

    Returns:
        Their mean; NaN if there are none.
    """
    times = np.asarray([] if call_ms is None else call_ms, dtype=float).ravel()
    return float(times.mean()) if times.size else math.nan


# -- all at once ---------------------------------------------------------------------------------


def evaluate(
    demo: Trajectory,
    repro: Trajectory,
    *,
    target: np.ndarray | None = None,
    excluded: tuple[float, float] | None = None,
    call_ms: Sequence[float] | np.ndarray | None = None,
    demos: Sequence[Trajectory] | None = None,
    reference: PowerLawReference | None = None,
) -> dict[str, float]:
    """Every measure of one trial, the ten and the extras, each resampling and filter done once.

    The values equal those of the single-measure functions called with the same context.

    Args:
        demo: the reference demonstration.
        repro: the realized trajectory.
        target: the target (final position) [mm]; default the demonstration's last point.
        excluded: the perturbation interval ``(t0, t1)`` [s] for :func:`jerk`.
        call_ms: the per-state ``velocity`` call times [ms] for :func:`compute_ms`.
        demos: the shape's demonstrations for :func:`power_law`.
        reference: the power-law ground truth; pass it (computed once per shape with
            :func:`powerlaw_reference`) when evaluating many trials, it is the costly part.

    Returns:
        ``{key: value}`` in the order of :data:`MEASURES`.
    """
    if reference is None:
        reference = powerlaw_reference([demo] if demos is None else demos)
    return evaluate_many([demo], [repro], reference, targets=[target], excluded=[excluded],
                         call_ms=[call_ms])[0]


def evaluate_many(
    demos: Sequence[Trajectory],
    repros: Sequence[Trajectory],
    reference: PowerLawReference,
    *,
    targets: Sequence[np.ndarray | None] | None = None,
    excluded: Sequence[tuple[float, float] | None] | None = None,
    call_ms: Sequence[Sequence[float] | np.ndarray | None] | None = None,
) -> list[dict[str, float]]:
    """:func:`evaluate` for many trials of one shape at once (what a lockstep batch needs).

    Trial ``k`` compares ``repros[k]`` with ``demos[k]`` in the context ``targets[k]``,
    ``excluded[k]``, ``call_ms[k]`` (each sequence optional, as the keywords of :func:`evaluate`).
    The values equal :func:`evaluate`'s; the demonstrations' resamplings are computed once per
    distinct demonstration and the DTW/Fréchet programme runs once for all the trials
    (:func:`~armbench.measures.literature.path_distances_many`).

    Args:
        demos: each trial's reference demonstration.
        repros: each trial's realized trajectory.
        reference: the shape's power-law ground truth (:func:`powerlaw_reference`).
        targets: each trial's target [mm] (None: its demonstration's last point).
        excluded: each trial's perturbation interval [s] (None: none).
        call_ms: each trial's per-state ``velocity`` call times [ms].

    Returns:
        One ``{key: value}`` per trial, in the order of :data:`MEASURES`.
    """
    # Imported here: the extras build on this module's resampling.
    from armbench.measures import literature

    n = len(repros)
    if len(demos) != n:
        raise ValueError(f"{len(demos)} demonstrations for {n} reproductions")
    targets = [None] * n if targets is None else targets
    excluded = [None] * n if excluded is None else excluded
    call_ms = [None] * n if call_ms is None else call_ms
    demo_cache: dict[int, tuple[np.ndarray, ...]] = {}

    def demo_samples(demo: Trajectory) -> tuple[np.ndarray, ...]:
        if id(demo) not in demo_cache:
            _, pos, vel = _time_samples(demo, M)
            s = _arclength(demo.pos)
            demo_cache[id(demo)] = (pos, vel, _speed(vel), _at_arclength(*s, M),
                                    _at_arclength(*s, literature.M_LITERATURE))
        return demo_cache[id(demo)]

    rows, paths_a, paths_b = [], [], []
    for demo, repro, target, interval, ms in zip(demos, repros, targets, excluded, call_ms,
                                                 strict=True):
        demo_pos, demo_vel, demo_speed, demo_path, demo_path_lit = demo_samples(demo)
        _, repro_pos, repro_vel = _time_samples(repro, M)
        repro_s = _arclength(repro.pos)
        paths_a.append(demo_path_lit)
        paths_b.append(_at_arclength(*repro_s, literature.M_LITERATURE))
        vel, acc, third = powerlaw.derivatives(repro.t, repro.pos, 3)
        rows.append({
            "path_rmse": _rmse(demo_path, _at_arclength(*repro_s, M)),
            "target_error": target_error(demo, repro, target=target),
            "velocity_rmse": _rmse(demo_vel, repro_vel),
            "speed_r2": _r2(demo_speed, _speed(repro_vel)),
            "target_velocity": target_velocity(demo, repro),
            "duration_error": duration_error(demo, repro),
            "trajectory_r2": _r2(demo_pos, repro_pos),
            "power_law": reference.relative_change(
                powerlaw.scores_from_derivatives(repro.t, vel, acc)),
            "jerk": _jerk_rms(repro.t, third, interval),
            "compute_ms": compute_ms(demo, repro, call_ms=ms),
            "swept_area": literature.area_between(demo_pos, repro_pos),
            "reached": literature.reached(demo, repro, target=target),
        })
    if rows:
        dtw, frechet = literature.path_distances_many(np.array(paths_a), np.array(paths_b))
        for row, d, f in zip(rows, dtw, frechet, strict=True):
            row["dtw"], row["frechet"] = float(d), float(f)
    return [{key: row[key] for key in MEASURES} for row in rows]
