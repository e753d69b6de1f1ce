"""A plain, loop-based second implementation of the measures, for cross-checking (tests only).

Written from the text of SPEC §6, §6.1, §6.2 and the definitions the docstrings of
``armbench.measures`` document where SPEC leaves room, not from that package's code: no running
sums, no anti-diagonals, no shared helpers, only loops, ``np.interp``, ``np.gradient`` and
``np.percentile``. It shares one thing with the package, as allowed: the low-pass filter
(``armbench.measures.powerlaw.lowpass``). Slow on purpose; never used outside tests.
"""

from __future__ import annotations

import math

import numpy as np

from armbench.data import Trajectory
from armbench.measures.powerlaw import lowpass

M = 1000
M_LITERATURE = 100
WINDOWS = [0.1 * k for k in range(2, 21)]
TOL = 1e-9  # time tolerance of the window rules [s]
VAR_MIN = 1e-8  # per-sample variance under which a log quantity "does not vary"


def _columns(x_new, x, values):
    return np.column_stack([np.interp(x_new, x, values[:, 0]), np.interp(x_new, x, values[:, 1])])


def time_normalized(traj: Trajectory):
    """Positions and velocities at M times uniform over the trajectory's own duration."""
    t_new = np.linspace(traj.t[0], traj.t[-1], M)
    return _columns(t_new, traj.t, traj.pos), _columns(t_new, traj.t, traj.vel)


def arclength_resampled(pos, m=M):
    """m points equally spaced along the polyline through pos (repeated points skipped)."""
    points = [pos[0]]
    lengths = [0.0]
    for k in range(1, len(pos)):
        step = math.hypot(pos[k][0] - pos[k - 1][0], pos[k][1] - pos[k - 1][1])
        if step > 0:
            points.append(pos[k])
            lengths.append(lengths[-1] + step)
    points = np.array(points)
    if lengths[-1] == 0:
        return np.array([pos[0]] * m)
    return _columns(np.linspace(0.0, lengths[-1], m), np.array(lengths), points)


def _rmse(a, b):
    total = 0.0
    for p, q in zip(a, b, strict=True):
        total += (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2
    return math.sqrt(total / len(a))


def _r2(ref, est):
    mean = sum(ref) / len(ref)
    num = sum((r - e) ** 2 for r, e in zip(ref, est, strict=True))
    den = sum((r - mean) ** 2 for r in ref)
    return 1.0 - num / den


def path_rmse(demo, repro):
    return _rmse(arclength_resampled(demo.pos), arclength_resampled(repro.pos))


def target_error(demo, repro, target=None):
    goal = demo.pos[-1] if target is None else target
    return math.hypot(repro.pos[-1][0] - goal[0], repro.pos[-1][1] - goal[1])


def velocity_rmse(demo, repro):
    return _rmse(time_normalized(demo)[1], time_normalized(repro)[1])


def speed_r2(demo, repro):
    vd, vr = time_normalized(demo)[1], time_normalized(repro)[1]
    return _r2([math.hypot(*v) for v in vd], [math.hypot(*v) for v in vr])


def target_velocity(demo, repro):
    return math.hypot(repro.vel[-1][0], repro.vel[-1][1])


def duration_error(demo, repro):
    return abs(1.0 - (repro.t[-1] - repro.t[0]) / (demo.t[-1] - demo.t[0]))


def trajectory_r2(demo, repro):
    xd, xr = time_normalized(demo)[0], time_normalized(repro)[0]
    mean = xd.sum(axis=0) / len(xd)
    num = sum((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 for p, q in zip(xd, xr, strict=True))
    den = sum((p[0] - mean[0]) ** 2 + (p[1] - mean[1]) ** 2 for p in xd)
    return 1.0 - num / den


def filtered_derivatives(traj, order):
    x = lowpass(traj.t, traj.pos)
    out = []
    for _ in range(order):
        x = np.column_stack(
            [np.gradient(x[:, k], traj.t, edge_order=2) for k in range(2)]
        )
        out.append(x)
    return out


def compliance(traj):
    """S(W) for each W of WINDOWS (SPEC §6.1 steps 1-4), window by window."""
    vel, acc = filtered_derivatives(traj, 2)
    n = len(traj.t)
    speed = [math.hypot(vel[i][0], vel[i][1]) for i in range(n)]
    half_median = 0.5 * float(np.median(speed))
    moving = [i for i in range(n) if speed[i] >= half_median]
    first, last = moving[0], moving[-1]
    kappa = {}
    for i in range(first, last + 1):
        if speed[i] > 0:
            kappa[i] = abs(vel[i][0] * acc[i][1] - vel[i][1] * acc[i][0]) / speed[i] ** 3
    low = np.percentile(list(kappa.values()), 30)
    kept = [i for i in sorted(kappa) if kappa[i] >= low and kappa[i] > 1e-6]
    times = [traj.t[i] for i in kept]
    logk = np.array([math.log(kappa[i]) for i in kept])
    logv = np.array([math.log(speed[i]) for i in kept])
    t_end = traj.t[last]
    scores = []
    for w in WINDOWS:
        r2s = []
        b = 0
        for a in range(len(kept)):
            if times[a] + w > t_end + TOL:
                continue
            b = max(a, b)
            while b < len(kept) and times[b] < times[a] + w - TOL:
                b += 1
            count = b - a
            if count < 3:
                continue
            x = logk[a:b] - logk[a:b].sum() / count  # two-pass: centre, then sum products
            y = logv[a:b] - logv[a:b].sum() / count
            sxx, syy, sxy = float(x @ x), float(y @ y), float(x @ y)
            if sxx <= VAR_MIN * count:
                continue
            r2s.append(0.0 if syy <= VAR_MIN * count else sxy**2 / (sxx * syy))
        scores.append(sum(r2s) / len(r2s) if r2s else math.nan)
    return scores


def power_law(demo_scores, repro_scores):
    """F from the demonstrations' S (one list per demonstration) and the reproduction's S."""
    ratios = []
    for k in range(len(WINDOWS)):
        complying = [s[k] for s in demo_scores if s[k] >= 0.35]  # NaN compares False
        if complying and not math.isnan(repro_scores[k]):
            ground = sum(complying) / len(complying)
            ratios.append((repro_scores[k] - ground) / ground)
    return sum(ratios) / len(ratios) if ratios else math.nan


def jerk(demo, repro, excluded=None):
    third = filtered_derivatives(repro, 3)[2]
    total, count = 0.0, 0
    for i in range(len(repro.t)):
        since = repro.t[i] - repro.t[0]
        if excluded is not None and excluded[0] <= since <= excluded[1] + 0.1:
            continue
        total += third[i][0] ** 2 + third[i][1] ** 2
        count += 1
    return math.sqrt(total / count)


def compute_ms(call_ms):
    return sum(call_ms) / len(call_ms)


def _costs(a, b):
    return [[math.hypot(p[0] - q[0], p[1] - q[1]) for q in b] for p in a]


def dtw(demo, repro):
    a = arclength_resampled(demo.pos, M_LITERATURE)
    b = arclength_resampled(repro.pos, M_LITERATURE)
    c = _costs(a, b)
    inf = math.inf
    d = [[inf] * len(b) for _ in a]
    for i in range(len(a)):
        for j in range(len(b)):
            if i == 0 and j == 0:
                d[i][j] = c[0][0]
                continue
            best = min(
                d[i - 1][j - 1] if i and j else inf,
                d[i - 1][j] if i else inf,
                d[i][j - 1] if j else inf,
            )
            d[i][j] = c[i][j] + best
    return d[-1][-1] / len(a)


def frechet(demo, repro):
    a = arclength_resampled(demo.pos, M_LITERATURE)
    b = arclength_resampled(repro.pos, M_LITERATURE)
    c = _costs(a, b)
    f = [[0.0] * len(b) for _ in a]
    for i in range(len(a)):
        for j in range(len(b)):
            if i == 0 and j == 0:
                f[i][j] = c[0][0]
            elif i == 0:
                f[i][j] = max(f[0][j - 1], c[i][j])
            elif j == 0:
                f[i][j] = max(f[i - 1][0], c[i][j])
            else:
                f[i][j] = max(min(f[i - 1][j], f[i - 1][j - 1], f[i][j - 1]), c[i][j])
    return f[-1][-1]


def swept_area(demo, repro):
    xd, xr = time_normalized(demo)[0], time_normalized(repro)[0]
    area = 0.0
    for i in range(M - 1):
        quad = [xd[i], xd[i + 1], xr[i + 1], xr[i]]
        twice = 0.0
        for k in range(4):
            x0, y0 = quad[k]
            x1, y1 = quad[(k + 1) % 4]
            twice += x0 * y1 - x1 * y0
        area += abs(twice) / 2.0
    return area


def reached(demo, repro, target=None):
    return 1.0 if target_error(demo, repro, target) <= 1.0 else 0.0
