"""Differential IK: the Jacobian, DLS against its formula, mink against DLS, the limits."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from armbench.errors import UnknownNameError
from armbench.sim.embodiment import build_model, get_embodiment
from armbench.sim.ik import (
    DAMPING,
    LIMIT_GAIN,
    LIMIT_MARGIN,
    DampedLeastSquares,
    MinkIK,
    make_ik,
    site_jacobian,
)
from armbench.sim.workspace import ArmGeometry, to_table

DT = 0.004


@pytest.fixture(scope="module")
def model():
    return build_model(get_embodiment())


@pytest.fixture(scope="module")
def geometry(model):
    return ArmGeometry.from_model(model)


def _sensed(model, q):
    """Joint anchors and pen tip from MuJoCo at each configuration, each (K, 3)."""
    data = mujoco.MjData(model)
    out = []
    for qk in q:
        data.qpos[:] = qk
        mujoco.mj_kinematics(model, data)
        out.append([data.site(n).xpos.copy() for n in ("shoulder", "elbow", "pen_tip")])
    return [np.array(a) for a in zip(*out, strict=True)]


def _workspace_q(geometry, n, seed=0):
    """Configurations with the pen inside the LASA workspace, well within the limits."""
    rng = np.random.default_rng(seed)
    r = 80.0 * np.sqrt(rng.uniform(0, 1, n))
    a = rng.uniform(0, 2 * np.pi, n)
    return geometry.inverse(to_table(np.c_[r * np.cos(a), r * np.sin(a)]))


def test_site_jacobian_equals_mujoco_jac_site(model, geometry):
    rng = np.random.default_rng(3)
    q = rng.uniform(geometry.lower, geometry.upper, (25, 2))
    J = site_jacobian(*_sensed(model, q))
    data = mujoco.MjData(model)
    jacp = np.zeros((3, model.nv))
    for k, qk in enumerate(q):
        data.qpos[:] = qk
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jacp, None, model.site("pen_tip").id)
        assert np.allclose(J[k], jacp[:2], atol=1e-12)
        assert np.allclose(jacp[2], 0.0)  # planar


def test_dls_is_the_damped_least_squares_formula(model, geometry):
    q = _workspace_q(geometry, 40)
    J = site_jacobian(*_sensed(model, q))
    xdot = np.random.default_rng(4).normal(0, 0.05, (40, 2))  # ≤ 0.2 m/s: no limit active
    qdot = DampedLeastSquares(model).solve(q, J, xdot, DT)
    lam2 = DAMPING**2
    for k in range(40):
        expect = J[k].T @ np.linalg.solve(J[k] @ J[k].T + lam2 * np.eye(2), xdot[k])
        assert np.allclose(qdot[k], expect, rtol=1e-10, atol=1e-14)


def test_dls_scales_the_whole_velocity_into_the_limits(model, geometry):
    q = _workspace_q(geometry, 10, seed=5)
    J = site_jacobian(*_sensed(model, q))
    ik = DampedLeastSquares(model)
    xdot = np.random.default_rng(6).normal(0, 1, (10, 2))
    xdot *= 5.0 / np.linalg.norm(xdot, axis=1, keepdims=True)  # 5 m/s: far over the limits
    qdot = ik.solve(q, J, xdot, DT)
    free = ik.solve(q, J, xdot * 1e-3, DT) * 1e3  # the same direction, unconstrained
    ratio = np.abs(qdot) / ik.velocity_limit
    assert np.allclose(ratio.max(axis=1), 1.0)
    cos = np.sum(qdot * free, axis=1) / np.linalg.norm(qdot, axis=1) / np.linalg.norm(free, axis=1)
    assert np.allclose(cos, 1.0)  # uniform scaling keeps the direction


def test_dls_does_not_drive_a_joint_past_its_limit(model, geometry):
    ik = DampedLeastSquares(model)
    q = np.array([[1.0, ik.lower[1] + 1e-3], [1.0, ik.upper[1] + 0.02]])  # near / past the IK's
    J = site_jacobian(*_sensed(model, q))
    want = np.array([[0.0, -2.0], [0.0, 2.0]])  # elbow velocities that would cross the limit
    xdot = np.einsum("kij,kj->ki", J, want)
    qdot = ik.solve(q, J, xdot, DT)
    assert qdot[0, 1] >= LIMIT_GAIN * (ik.lower[1] - q[0, 1]) / DT - 1e-12
    assert q[0, 1] + qdot[0, 1] * DT >= ik.lower[1] - 1e-12
    assert qdot[1, 1] <= 0.0  # past the limit: never further
    assert np.allclose(ik.lower, model.jnt_range[:, 0] + LIMIT_MARGIN)


def test_dls_rows_do_not_depend_on_the_batch(model, geometry):
    q = _workspace_q(geometry, 9, seed=7)
    J = site_jacobian(*_sensed(model, q))
    xdot = np.random.default_rng(8).normal(0, 0.1, (9, 2))
    ik = DampedLeastSquares(model)
    whole = ik.solve(q, J, xdot, DT)
    for k in range(9):
        assert np.array_equal(ik.solve(q[k : k + 1], J[k : k + 1], xdot[k : k + 1], DT)[0], whole[k])


def test_mink_equals_dls_where_no_limit_is_active(model, geometry):
    q = _workspace_q(geometry, 30, seed=9)
    J = site_jacobian(*_sensed(model, q))
    xdot = np.random.default_rng(10).normal(0, 0.05, (30, 2))
    a = DampedLeastSquares(model).solve(q, J, xdot, DT)
    b = MinkIK(model).solve(q, J, xdot, DT)
    assert np.allclose(a, b, rtol=1e-7, atol=1e-10)


def test_mink_keeps_its_velocity_and_joint_limits(model):
    ik = MinkIK(model)
    q = np.array([[1.0, ik.upper[1] - 1e-3], [1.0, 1.5]])
    J = site_jacobian(*_sensed(model, q))
    xdot = np.einsum("kij,kj->ki", J, np.array([[0.0, 2.0], [40.0, 40.0]]))
    qdot = ik.solve(q, J, xdot, DT)
    assert q[0, 1] + qdot[0, 1] * DT <= ik.upper[1] + 1e-9
    assert np.all(np.abs(qdot[1]) <= ik.velocity_limit + 1e-9)


def test_solvers_are_chosen_by_name(model):
    assert make_ik("dls", model).name == "dls"
    assert make_ik("mink", model).name == "mink"
    with pytest.raises(UnknownNameError, match="Did you mean 'mink'.*dls, mink"):
        make_ik("minc", model)
