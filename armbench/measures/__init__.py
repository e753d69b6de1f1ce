"""The measures of the benchmark: the ten of the paper, the power law, and the literature's extras.

SPEC §6. Every measure is one pure function ``fn(demo, repro, **context) -> float`` named by its
key in :data:`MEASURES`; :func:`evaluate` computes them all for one trial, and
:func:`evaluate_many` for a batch of trials of one shape::

    from armbench.measures import evaluate, powerlaw_reference

    reference = powerlaw_reference(shape.demos)           # once per shape
    row = evaluate(demo, realized, target=target, excluded=(t_p, t_p + tau_d),
                   call_ms=call_ms, reference=reference)  # {key: value}, MEASURES order

- :mod:`~armbench.measures.core`: resampling, the ten measures, :func:`evaluate`.
- :mod:`~armbench.measures.powerlaw`: two-thirds power-law compliance (SPEC §6.1) and the low-pass
  filter it shares with the jerk.
- :mod:`~armbench.measures.literature`: DTW, Fréchet, swept area, target reached (SPEC §6.2).
"""

from armbench.measures.core import (
    EXTRA_KEYS,
    JERK_MARGIN,
    MEASURE_KEYS,
    MEASURES,
    REACH_MM,
    M,
    MeasureInfo,
    compute_ms,
    duration_error,
    evaluate,
    evaluate_many,
    jerk,
    path_rmse,
    power_law,
    resample_arclength,
    resample_time,
    speed_r2,
    target_error,
    target_velocity,
    trajectory_r2,
    velocity_rmse,
)
from armbench.measures.literature import (
    M_LITERATURE,
    area_between,
    dtw,
    dtw_distance,
    frechet,
    frechet_distance,
    path_distances,
    path_distances_many,
    reached,
    swept_area,
)
from armbench.measures.powerlaw import (
    WINDOWS,
    PowerLawReference,
    compliance_scores,
    lowpass,
    powerlaw_reference,
)

__all__ = [
    "EXTRA_KEYS",
    "JERK_MARGIN",
    "MEASURES",
    "MEASURE_KEYS",
    "M_LITERATURE",
    "REACH_MM",
    "WINDOWS",
    "M",
    "MeasureInfo",
    "PowerLawReference",
    "area_between",
    "compliance_scores",
    "compute_ms",
    "dtw",
    "dtw_distance",
    "duration_error",
    "evaluate",
    "evaluate_many",
    "frechet",
    "frechet_distance",
    "jerk",
    "lowpass",
    "path_distances",
    "path_distances_many",
    "path_rmse",
    "power_law",
    "powerlaw_reference",
    "reached",
    "resample_arclength",
    "resample_time",
    "speed_r2",
    "swept_area",
    "target_error",
    "target_velocity",
    "trajectory_r2",
    "velocity_rmse",
]
