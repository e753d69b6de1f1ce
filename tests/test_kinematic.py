"""The kinematic simulator: eq. 1, perturbations as displacements, end rules (SPEC §4.2–4.3)."""

from __future__ import annotations

import numpy as np
import pytest

from armbench.methods import get_method
from armbench.scenarios import TrialParams, draw_params
from armbench.sim import KinematicSimulator, setup_trial
from armbench.sim.base import END_DISTANCE, END_SPEED


class Constant:
    """A method that always commands the same velocity (no armbench base class)."""

    def __init__(self, v=(10.0, 0.0)):
        self.v = np.asarray(v, float)

    def fit(self, shape):
        return self

    def reset(self, start, target):
        self.k = len(start)

    def velocity(self, x, target, t):
        return np.tile(self.v, (len(x), 1))


def _run(method, shape, params):
    return KinematicSimulator().simulate(method, shape, [setup_trial(shape, p) for p in params])


def test_euler_integration_of_eq1(lasa):
    shape = lasa["Angle"]
    out = _run(Constant((10.0, -5.0)), shape, [TrialParams("none", 0, 0)])[0]
    tr = out.trajectory
    assert out.status == "timed_out"
    np.testing.assert_allclose(tr.t, np.arange(len(tr)) * shape.dt)
    expected = shape.demos[0].start + tr.t[:, None] * np.array([10.0, -5.0])
    np.testing.assert_allclose(tr.pos, expected, atol=1e-9)
    assert tr.t[-1] >= 3 * shape.demos[0].duration - 1e-9


def test_linear_arrives_and_ends_by_the_rule(lasa):
    shape = lasa["Sine"]
    m = get_method("linear")().fit(shape)
    out = _run(m, shape, [draw_params(shape, "none", k) for k in range(7)])
    for o in out:
        assert o.status == "ok"
        tr = o.trajectory
        assert np.linalg.norm(tr.end) < END_DISTANCE
        assert np.linalg.norm(tr.vel[-1]) < END_SPEED
        # the sample before had not arrived yet
        assert (np.linalg.norm(tr.pos[-2]) >= END_DISTANCE
                or np.linalg.norm(tr.vel[-2]) >= END_SPEED)


def test_start_displacement(lasa):
    shape = lasa["Angle"]
    p = draw_params(shape, "start", 3)
    tr = _run(get_method("linear")().fit(shape), shape, [p])[0].trajectory
    np.testing.assert_allclose(tr.start, shape.demos[3].start + p.amplitude * np.array(p.direction))


def test_push_is_one_displacement_at_tp(lasa):
    shape = lasa["Angle"]
    p = TrialParams("push", 0, 0, amplitude=5.0, direction=(0.6, 0.8), t_p=0.5, duration=0.05)
    v = np.array([10.0, 0.0])
    tr = _run(Constant(v), shape, [p])[0].trajectory
    steps = np.diff(tr.pos, axis=0)
    jumps = np.flatnonzero(np.linalg.norm(steps - shape.dt * v, axis=1) > 1e-9)
    assert len(jumps) == 1
    k = jumps[0]
    assert tr.t[k] <= 0.5 < tr.t[k] + shape.dt
    np.testing.assert_allclose(steps[k], shape.dt * v + [3.0, 4.0])


def test_continuous_push_adds_speed_over_the_interval(lasa):
    shape = lasa["Angle"]
    p = TrialParams("continuous-push", 0, 0, speed=20.0, direction=(1.0, 0.0), t_p=0.3,
                    duration=0.6)
    tr = _run(Constant((0.0, 0.0)), shape, [p])[0].trajectory
    total = tr.pos[-1] - tr.pos[0]
    n_steps = np.sum((tr.t[:-1] >= 0.3) & (tr.t[:-1] < 0.9))
    np.testing.assert_allclose(total, [20.0 * shape.dt * n_steps, 0.0], atol=1e-9)
    assert n_steps == pytest.approx(0.6 / shape.dt, abs=1)


def test_moving_target_moves_target_and_method_follows(lasa):
    shape = lasa["Angle"]
    m = get_method("linear")().fit(shape)
    p = TrialParams("moving-target", 0, 0, speed=10.0, direction=(0.0, 1.0), t_p=0.2,
                    duration=0.5)
    o = _run(m, shape, [p])[0]
    n_steps = round(0.5 / shape.dt)
    assert abs(o.final_target[1] - 10.0 * shape.dt * n_steps) <= 10.0 * shape.dt
    assert o.status == "ok"
    assert np.linalg.norm(o.trajectory.end - o.final_target) < END_DISTANCE


def test_motion_does_not_end_before_the_perturbation_is_over(lasa):
    shape = lasa["Angle"]

    class AtTarget(Constant):
        def velocity(self, x, target, t):
            return np.zeros_like(x)

    start = TrialParams("push", 0, 0, amplitude=0.0, direction=(1.0, 0.0), t_p=1.0,
                        duration=0.05)
    s = setup_trial(shape, start)
    s = type(s)(s.params, s.demo, s.target.copy(), s.target, s.time_limit, s.settle_after)
    o = KinematicSimulator().simulate(AtTarget(), shape, [s])[0]
    assert o.status == "ok"
    assert o.trajectory.t[-1] == pytest.approx(1.05, abs=shape.dt)


def test_batch_equals_singles(lasa):
    shape = lasa["Multi_Models_2"]
    m = get_method("linear")().fit(shape)
    params = [draw_params(shape, sc, k) for sc in ("push", "continuous-push", "moving-target",
                                                    "start") for k in range(3)]
    batch = _run(m, shape, params)
    for p, b in zip(params, batch, strict=True):
        single = _run(m, shape, [p])[0]
        assert single.status == b.status
        assert single.trajectory == b.trajectory
        np.testing.assert_array_equal(single.target_path, b.target_path)


class Bad(Constant):
    def __init__(self, mode, row=1):
        super().__init__()
        self.mode, self.row = mode, row

    def velocity(self, x, target, t):
        v = np.tile(self.v, (len(x), 1))
        if t < 0.1:
            return v
        if self.mode == "raise":
            raise RuntimeError("boom")
        if self.mode == "nan" and len(x) > self.row:
            v[self.row] = np.nan
        if self.mode == "nan" and len(x) == 1 and self.k_single:
            v[0] = np.nan
        if self.mode == "shape":
            return v[:, :1]
        if self.mode == "fast":
            v[:] = 1e7
        return v

    def reset(self, start, target):
        super().reset(start, target)
        # in a batch row `row` misbehaves; alone, only the trial that was that row does
        self.k_single = len(start) == 1 and np.allclose(start[0], self.bad_start)


@pytest.mark.parametrize(
    ("mode", "reason"),
    [("raise", "velocity raised RuntimeError: boom"), ("nan", "NaN"), ("shape", "shape"),
     ("fast", "exceeds")],
)
def test_bad_velocities_fail_the_trial_with_reason(lasa, mode, reason):
    shape = lasa["Angle"]
    params = [TrialParams("none", k, k) for k in range(3)]
    m = Bad(mode)
    m.bad_start = shape.demos[1].start
    out = _run(m, shape, params)
    if mode == "nan":
        assert [o.status for o in out] == ["timed_out", "failed", "timed_out"]
    else:
        assert all(o.status == "failed" for o in out)
    failed = [o for o in out if o.status == "failed"]
    assert all(reason in o.reason for o in failed)
