"""The time-indexed reference methods: DMP, ProMP and TP-GMM (SPEC §3, §8; METHODS.md).

Every behaviour is checked for all three through the same parameterized tests: fitting, reaching
the target from each demonstration's start under the benchmark's end rule, following the
demonstrations better than the linear attractor, batch = single motions, reaction to a push, a
moving target, irregular call times, save/load, and the start blending of ``Multi_Models`` sets.
The default run uses three shapes (one ``Multi_Models``); the ``slow`` test covers all 30.
``lasa`` is the session fixture of ``conftest.py``.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from armbench import measures
from armbench.data import Shape, Trajectory
from armbench.errors import ConfigError, MethodError
from armbench.methods import _blend
from armbench.methods.base import get_method, load_method
from armbench.methods.dmp import DMP
from armbench.methods.linear import Linear
from armbench.methods.promp import ProMP
from armbench.methods.tpgmm import TPGMM

METHODS = {"dmp": DMP, "promp": ProMP, "tpgmm": TPGMM}
FAST_SHAPES = ("Angle", "Sshape", "Multi_Models_1")

#: The benchmark's end rule (SPEC §4.3): within 1 mm of the target, slower than 1 mm/s ...
END_DISTANCE, END_SPEED = 1.0, 1.0
#: ... before 3× the reference demonstration's duration.
TIME_LIMIT_FACTOR = 3.0


# --------------------------------------------------------------------------- helpers
def rollout(
    method,
    shape: Shape,
    start: np.ndarray,
    target: np.ndarray,
    limit: np.ndarray,
    *,
    push: tuple[float, np.ndarray] | None = None,
    target_velocity: tuple[float, float, np.ndarray] | None = None,
    step: float | None = None,
) -> dict:
    """Integrate ``x += h · v`` for K motions until each ends (or times out).

    Args:
        method: fitted.
        shape: its shape.
        start, target: (K, 2) [mm].
        limit: (K,) time limits [s].
        push: ``(t_p, displacement (K, 2))``: added to x once, at the first step at or after t_p.
        target_velocity: ``(t0, t1, (K, 2))``: the target moves at this velocity in [t0, t1).
        step: the control period ``h`` [s] (the shape's ``dt`` unless given).

    Returns:
        ``paths`` (list of (n_k, 2)), ``t_end`` (K,) [s] (NaN = timed out), ``v`` (n, K, 2) with
        the velocities of every call, ``target`` the final targets (K, 2).
    """
    h = shape.dt if step is None else step
    x, target = start.astype(float).copy(), target.astype(float).copy()
    K = len(x)
    method.reset(x.copy(), target.copy())
    active = np.ones(K, dtype=bool)
    t_end = np.full(K, np.nan)
    paths: list[list[np.ndarray]] = [[x[k].copy()] for k in range(K)]
    vs = []
    pushed = False
    settle = 0.0
    if push is not None:
        settle = push[0]
    if target_velocity is not None:
        settle = target_velocity[1]
    for i in range(int(np.ceil(limit.max() / h)) + 1):
        t = i * h
        v = method.velocity(x.copy(), target.copy(), t)
        assert v.shape == (K, 2) and np.isfinite(v).all()
        vs.append(v.copy())
        arrived = (np.linalg.norm(x - target, axis=1) < END_DISTANCE) & (
            np.linalg.norm(v, axis=1) < END_SPEED
        )
        ended = active & arrived & (t >= settle)
        t_end[ended] = t
        active &= ~ended & (t < limit)
        if not active.any():
            break
        x = x + h * v * active[:, None]
        if push is not None and not pushed and t + h >= push[0]:
            x = x + push[1] * active[:, None]
            pushed = True
        if target_velocity is not None and target_velocity[0] <= t < target_velocity[1]:
            target = target + h * target_velocity[2] * active[:, None]
        for k in np.flatnonzero(active):
            paths[k].append(x[k].copy())
    return {"paths": [np.array(p) for p in paths], "t_end": t_end, "v": np.array(vs), "target": target}


def path_rmse(demo: np.ndarray, repro: np.ndarray) -> float:
    """SPEC §6 measure 1 (:func:`armbench.measures.path_rmse`) on two paths (n, 2) [mm]."""

    def as_trajectory(path: np.ndarray) -> Trajectory:  # the measure reads positions only
        return Trajectory(np.arange(len(path), dtype=float), path, np.zeros_like(path))

    return measures.path_rmse(as_trajectory(demo), as_trajectory(repro))


def demo_setup(shape: Shape) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each demonstration's start, end and time limit: (J, 2), (J, 2), (J,)."""
    start = np.array([d.start for d in shape.demos])
    target = np.array([d.end for d in shape.demos])
    limit = TIME_LIMIT_FACTOR * np.array([d.duration for d in shape.demos])
    return start, target, limit


def reproduce(method, shape: Shape) -> tuple[list[float], list[float], np.ndarray]:
    """Path RMSE of ``method`` and of the linear attractor per demonstration, and ``t_end``."""
    start, target, limit = demo_setup(shape)
    out = rollout(method, shape, start, target, limit)
    lin = rollout(Linear().fit(shape), shape, start, target, limit)
    ours = [path_rmse(d.pos, p) for d, p in zip(shape.demos, out["paths"], strict=True)]
    base = [path_rmse(d.pos, p) for d, p in zip(shape.demos, lin["paths"], strict=True)]
    return ours, base, out["t_end"]


_FITTED: dict[tuple[str, str], object] = {}


def fitted(name: str, shape: Shape):
    """A method fitted on ``shape``, cached for the module (fitting is deterministic)."""
    key = (name, shape.name)
    if key not in _FITTED:
        _FITTED[key] = METHODS[name]().fit(shape)
    return _FITTED[key]


# --------------------------------------------------------------------------- registry, checks
@pytest.mark.parametrize("name", METHODS)
def test_registered_under_its_name(name):
    assert get_method(name) is METHODS[name]
    assert set(METHODS[name].hyperparameters()) >= {"blend_width"}


@pytest.mark.parametrize(
    ("name", "bad"),
    [
        ("dmp", {"n_basis": 1}),
        ("dmp", {"stiffness": -1.0}),
        ("dmp", {"alpha_s": 0}),
        ("promp", {"gain": 0.0}),
        ("promp", {"gain_ratio": 0.5}),
        ("promp", {"n_basis": 3.5}),
        ("tpgmm", {"n_components": 0}),
        ("tpgmm", {"stiffness": float("nan")}),
        ("tpgmm", {"damping": -2.0}),
    ],
)
def test_bad_hyperparameters_raise_config_error(name, bad):
    with pytest.raises(ConfigError, match=next(iter(bad))):
        METHODS[name](**bad)


@pytest.mark.parametrize("name", METHODS)
def test_misuse_raises_method_error(name, lasa):
    shape = lasa["Angle"]
    with pytest.raises(MethodError, match="fit"):
        METHODS[name]().reset(np.zeros((1, 2)), np.zeros((1, 2)))
    m = fitted(name, shape)
    fresh = METHODS[name]()
    for key in fresh.state_keys:
        setattr(fresh, key, getattr(m, key))
    with pytest.raises(MethodError, match="reset"):
        fresh.velocity(np.zeros((1, 2)), np.zeros((1, 2)), 0.0)
    fresh.reset(np.ones((2, 2)), np.zeros((2, 2)))
    with pytest.raises(MethodError, match=r"K = 2"):
        fresh.velocity(np.zeros((3, 2)), np.zeros((3, 2)), 0.0)


@pytest.mark.parametrize("name", METHODS)
def test_fitting_is_deterministic(name, lasa):
    shape = lasa["Multi_Models_1"]
    a, b = METHODS[name]().fit(shape), METHODS[name]().fit(shape)
    for key in a.state_keys:
        np.testing.assert_array_equal(np.asarray(getattr(a, key)), np.asarray(getattr(b, key)))


# --------------------------------------------------------------------------- reproduction
@pytest.mark.parametrize("shape_name", FAST_SHAPES)
@pytest.mark.parametrize("name", METHODS)
def test_reaches_target_and_beats_linear(name, shape_name, lasa):
    shape = lasa[shape_name]
    ours, base, t_end = reproduce(fitted(name, shape), shape)
    assert not np.isnan(t_end).any(), f"timed out from demonstrations {np.flatnonzero(np.isnan(t_end))}"
    assert np.mean(ours) < np.mean(base)
    assert np.mean(ours) < 3.0  # mm: it follows the demonstrations closely


@pytest.mark.parametrize("name", METHODS)
def test_multi_models_start_follows_its_own_shape(name, lasa):
    """From each region's start, the motion stays near that region's demonstrations."""
    shape = lasa["Multi_Models_1"]
    starts = _blend.demo_starts(shape)
    regions = _blend.start_regions(starts, shape.span)
    ours, _, _ = reproduce(fitted(name, shape), shape)
    assert len(set(regions.tolist())) == 3
    assert max(ours) < 2.0  # an average over regions would be ≥ 10 mm off


@pytest.mark.parametrize("name", METHODS)
def test_batch_equals_single_motions(name, lasa):
    shape = lasa["Multi_Models_1"]
    start, target, limit = demo_setup(shape)
    start = start[[0, 3, 5]] + np.array([[2.0, -1.0], [0.0, 3.0], [-4.0, 1.0]])
    target, limit = target[[0, 3, 5]], np.full(3, 1.0)
    batch = rollout(fitted(name, shape), shape, start, target, limit)["v"]
    for k in range(3):
        single = rollout(fitted(name, shape), shape, start[k : k + 1], target[k : k + 1], limit[k : k + 1])[
            "v"
        ]
        n = min(len(single), len(batch))
        np.testing.assert_allclose(batch[:n, k], single[:n, 0], rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", METHODS)
def test_push_changes_the_motion_and_it_still_converges(name, lasa):
    shape = lasa["Sshape"]
    start, target, limit = demo_setup(shape)
    start, target, limit = start[:1], target[:1], limit[:1]
    t_p = 0.4 * shape.demos[0].duration
    free = rollout(fitted(name, shape), shape, start, target, limit)
    pushed = rollout(fitted(name, shape), shape, start, target, limit, push=(t_p, np.array([[4.0, -3.0]])))
    i = int(np.ceil(t_p / shape.dt)) + 2  # the first calls that see the pushed position
    dv = np.linalg.norm(pushed["v"][i : i + 20, 0] - free["v"][i : i + 20, 0], axis=1)
    assert dv.max() > 1.0  # mm/s: the method reacts to the measured position
    assert not np.isnan(pushed["t_end"]).any()
    assert np.linalg.norm(pushed["paths"][0][-1] - target[0]) < END_DISTANCE


@pytest.mark.parametrize("name", METHODS)
def test_follows_a_moving_target(name, lasa):
    shape = lasa["Angle"]
    start, target, limit = demo_setup(shape)
    start, target, limit = start[:2], target[:2], limit[:2] + 1.0
    vel = np.array([[15.0, 5.0], [-10.0, 10.0]])
    out = rollout(fitted(name, shape), shape, start, target, limit, target_velocity=(1.0, 1.6, vel))
    moved = target + 0.6 * vel
    np.testing.assert_allclose(out["target"], moved, atol=0.1)
    assert not np.isnan(out["t_end"]).any()
    for k in range(2):
        assert np.linalg.norm(out["paths"][k][-1] - moved[k]) < END_DISTANCE


@pytest.mark.parametrize("name", METHODS)
def test_internal_state_follows_elapsed_time(name, lasa):
    """Calling at twice the control period traces nearly the same path: state is time-integrated."""
    shape = lasa["Angle"]
    start, target, limit = demo_setup(shape)
    start, target, limit = start[:1], target[:1], limit[:1]
    fine = rollout(fitted(name, shape), shape, start, target, limit)
    coarse = rollout(fitted(name, shape), shape, start, target, limit, step=2 * shape.dt)
    assert not np.isnan(coarse["t_end"]).any()
    assert path_rmse(fine["paths"][0], coarse["paths"][0]) < 1.0
    assert abs(coarse["t_end"][0] - fine["t_end"][0]) < 0.1 * fine["t_end"][0]


@pytest.mark.parametrize("name", METHODS)
def test_save_load_round_trip(name, lasa, tmp_path):
    shape = lasa["Multi_Models_1"]
    m = fitted(name, shape)
    loaded = load_method(m.save(tmp_path / f"{name}.npz"))
    assert type(loaded) is type(m) and loaded.get_params() == m.get_params()
    start, target, _ = demo_setup(shape)
    a = rollout(m, shape, start, target, np.full(len(start), 0.5))["v"]
    b = rollout(loaded, shape, start, target, np.full(len(start), 0.5))["v"]
    np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------------- blending helper
def test_start_regions_and_weights(lasa):
    for name, n_regions in [("Angle", 1), ("Line", 1), ("Multi_Models_1", 3), ("Multi_Models_2", 2)]:
        shape = lasa[name]
        starts = _blend.demo_starts(shape)
        regions = _blend.start_regions(starts, shape.span)
        assert len(set(regions.tolist())) == n_regions, name
        width = _blend.kernel_width(starts, regions)
        assert _blend.MIN_WIDTH <= width < 0.2 * shape.span
    beta = _blend.blend_weights(starts, starts, width)  # Multi_Models_2
    np.testing.assert_allclose(beta.sum(axis=1), 1.0)
    same = regions[:, None] == regions[None, :]
    assert (beta[~same] < 1e-6).all()  # another region's demonstrations get no weight
    far = _blend.blend_weights(starts, np.array([[1e4, 0.0]]), width)
    assert np.isfinite(far).all() and far.sum() == pytest.approx(1.0)


# --------------------------------------------------------------------------- all 30 shapes
@pytest.mark.slow
@pytest.mark.parametrize("name", METHODS)
def test_every_lasa_shape(name, lasa):
    """Fits < 60 s, reaches every target in 3× the duration, beats linear on ≥ 25 of 30 shapes."""
    wins, report = 0, []
    for shape in lasa.values():
        tic = time.perf_counter()
        m = METHODS[name]().fit(shape)
        fit_s = time.perf_counter() - tic
        ours, base, t_end = reproduce(m, shape)
        assert fit_s < 60.0, f"{shape.name}: fit took {fit_s:.1f} s"
        assert not np.isnan(t_end).any(), f"{shape.name}: timed out"
        wins += np.mean(ours) < np.mean(base)
        report.append(f"{shape.name}: {np.mean(ours):.2f} vs {np.mean(base):.2f} mm, {fit_s:.2f} s")
    assert len(report) == 30
    assert wins >= 25, "\n".join(report)


# --------------------------------------------------------------------------- per-step shortcuts
def test_promp_variance_by_anti_diagonals():
    """``Σ(z) = φ(z)ᵀ C φ(z)`` from the 2B − 1 anti-diagonal sums equals the full quadratic form."""
    m = ProMP()
    rng = np.random.default_rng(1)
    X = rng.normal(size=(3, m.n_basis, 60))
    cov = X @ X.swapaxes(1, 2) / 60 + 0.1 * np.eye(m.n_basis)  # (3, B, B)
    even, odd = m._variance_terms(cov)
    z = np.linspace(0.0, m._z_end, 41)
    phi, _ = m._basis(z)  # (Z, B)
    direct = np.einsum("za,kab,zb->kz", phi, cov, phi)
    u = (z[:, None] - m._c) / m._sd
    psi = np.exp(-0.5 * u**2)
    terms = (psi**2) @ even.T + (psi[:, :-1] * psi[:, 1:]) @ odd.T  # (Z, 3)
    np.testing.assert_allclose(terms.T / psi.sum(axis=1) ** 2, direct, rtol=1e-12)


def test_tpgmm_solve_spd():
    from armbench.methods.tpgmm import _PAIRS, _solve_spd

    rng = np.random.default_rng(2)
    X = rng.normal(size=(2, 5, 4, 6))
    M = X @ X.swapaxes(-1, -2) + 1e-3 * np.eye(4)  # (R, K, 4, 4)
    rhs = rng.normal(size=(2, 5, 4))
    packed = np.stack([M[..., i, j] for i, j in _PAIRS], axis=1)  # (R, 10, K)
    y = _solve_spd(packed, rhs.transpose(0, 2, 1))  # (R, 4, K)
    np.testing.assert_allclose(y.transpose(0, 2, 1), np.linalg.solve(M, rhs[..., None])[..., 0], rtol=1e-10)


def test_tpgmm_reference_is_the_product_of_the_frames(lasa):
    """The reference equals Calinon's TP-GMR computed as written: per frame in the world, inverses."""
    from armbench.methods.tpgmm import _rotation

    shape = lasa["Multi_Models_1"]
    m = fitted("tpgmm", shape)
    rng = np.random.default_rng(3)
    start = _blend.demo_starts(shape)[[0, 2, 4, 6]] + shape.target + rng.normal(0, 2, (4, 2))
    target = np.tile(shape.target, (4, 1))
    m.reset(start, target)
    moved = target + np.array([3.0, -1.0])  # the target frame follows the current target
    mu, cov = m.means, m.covs  # (R, C, P, 5), (R, C, P, 5, 5)
    a = cov[..., 1:, 0] / cov[..., 0, 0][..., None]
    S = cov[..., 1:, 1:] - a[..., :, None] * cov[..., 0, 1:][..., None, :]
    A = np.zeros((4, 4, 4))
    A[:, :2, :2] = A[:, 2:, 2:] = _rotation(target - start)
    for t in (0.0, 0.3, 1.1, 2.5):
        z = t / m._tau  # (K,)
        logh = np.log(m.priors) - 0.5 * np.log(2 * np.pi * cov[..., 0, 0, 0]) - 0.5 * (
            z[:, None, None] - mu[..., 0, 0]
        ) ** 2 / cov[..., 0, 0, 0]
        h = np.exp(logh - logh.max(axis=2, keepdims=True))
        h /= h.sum(axis=2, keepdims=True)  # (K, R, C)
        m_loc = mu[..., 1:] + a * (z[:, None, None, None, None] - mu[..., :1])  # (K, R, C, P, 4)
        mp = np.einsum("krc,krcpi->krpi", h, m_loc)
        Sp = np.einsum("krc,rcpij->krpij", h, S)
        mw = np.einsum("kij,krpj->krpi", A, mp)
        mw[:, :, 0, :2] += start[:, None]
        mw[:, :, 1, :2] += moved[:, None]
        prec = np.linalg.inv(np.einsum("kij,krpjl,kml->krpim", A, Sp, A))
        m_hat = np.linalg.solve(prec.sum(axis=2), (prec @ mw[..., None]).sum(axis=2))[..., 0]
        ref = np.einsum("kr,kri->ki", m._rho, m_hat)
        x_hat, x_dot = m.reference(moved, t)
        np.testing.assert_allclose(x_hat, ref[:, :2], rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(x_dot, ref[:, 2:] / m._tau[:, None], rtol=1e-10, atol=1e-9)
