"""The GMM/GMR helper and the three mixture-based methods: GMR, SEDS and CLF-DM.

The default run covers three shapes (one of them a ``Multi_Models`` set); ``-m slow`` runs every
LASA shape. Arrival is checked with the benchmark's own kinematic simulator (explicit Euler at the
shape's ``dt``, the end rule of SPEC §4.3) on the ``none`` scenario (every demonstration's start)
and the ``start`` scenario (100 displaced starts, ``a ~ N(0.1 l, 0.05 l)``).
"""

from __future__ import annotations

import time
from functools import cache

import numpy as np
import pytest

from armbench.data import load_dataset
from armbench.errors import ConfigError, MethodError
from armbench.methods.base import get_method, load_method
from armbench.methods.clfdm import CLFDM, energy, energy_gradient
from armbench.methods.gmm import GMM, Regressor, fit_gmm, kmeans_pp, responsibilities
from armbench.methods.gmr import GMR
from armbench.methods.linear import Linear
from armbench.methods.seds import SEDS
from tests.closed_loop import arrived, mean_path_rmse, run

FAST_SHAPES = ("Angle", "Khamesh", "Multi_Models_4")
ALL_SHAPES = tuple(load_dataset())
METHODS = {"gmr": GMR, "seds": SEDS, "clfdm": CLFDM}
STABLE = ("seds", "clfdm")
N_DISPLACED = 100


_FIT_SECONDS: dict[tuple[str, str], float] = {}


@cache
def _fitted(method: str, name: str):
    tic = time.perf_counter()
    m = METHODS[method]().fit(load_dataset()[name])
    _FIT_SECONDS[method, name] = time.perf_counter() - tic
    return m


def _check_arrival(method: str, name: str) -> None:
    shape = load_dataset()[name]
    m = _fitted(method, name)
    demo_starts = run(m, shape, "none", len(shape.demos))
    assert all(arrived(o) for o in demo_starts), [o.reason for o in demo_starts]
    displaced = run(m, shape, "start", N_DISPLACED)
    rate = np.mean([arrived(o) for o in displaced])
    assert rate >= 0.99, f"{method} on {name}: {rate:.0%} of displaced starts arrive"


def _polar_grid(radius: float, n_r: int = 40, n_a: int = 90) -> np.ndarray:
    """Points on rings from 10⁻³ · radius to radius, shape (n_r · n_a, 2) [mm]."""
    r = radius * np.geomspace(1e-3, 1.0, n_r)
    a = np.linspace(0, 2 * np.pi, n_a, endpoint=False)
    return (r[:, None, None] * np.stack([np.cos(a), np.sin(a)], axis=-1)[None]).reshape(-1, 2)


# ----------------------------------------------------------------------------- the helper
def _three_blobs(n: int = 300, seed: int = 0):
    rng = np.random.default_rng(seed)
    means = np.array([[-10.0, 0.0], [10.0, 5.0], [0.0, 20.0]])
    covs = np.array([[[2.0, 0.5], [0.5, 1.0]], [[1.0, -0.3], [-0.3, 1.5]], [[0.5, 0.0], [0.0, 3.0]]])
    counts = np.array([n // 2, n // 3, n - n // 2 - n // 3])
    data = np.vstack([rng.multivariate_normal(m, c, k) for m, c, k in zip(means, covs, counts, strict=True)])
    return data, means, covs, counts / n


def test_em_recovers_a_known_mixture():
    data, means, covs, priors = _three_blobs(3000)
    gmm = fit_gmm(data, 3, np.random.default_rng(0), reg=1e-6)
    order = [int(np.argmin(np.linalg.norm(gmm.means - m, axis=1))) for m in means]
    assert sorted(order) == [0, 1, 2]
    np.testing.assert_allclose(gmm.means[order], means, atol=0.15)
    np.testing.assert_allclose(gmm.covs[order], covs, atol=0.25)
    np.testing.assert_allclose(gmm.priors[order], priors, atol=0.02)
    assert np.isclose(gmm.priors.sum(), 1.0)


def test_em_is_deterministic_under_a_seed_and_regularized():
    data = _three_blobs()[0]
    a = fit_gmm(data, 4, np.random.default_rng(7), reg=1e-2)
    b = fit_gmm(data, 4, np.random.default_rng(7), reg=1e-2)
    for x, y in zip((a.priors, a.means, a.covs), (b.priors, b.means, b.covs), strict=True):
        np.testing.assert_array_equal(x, y)
    # reg is in units of each dimension's variance: every covariance keeps at least that much
    floor = 1e-2 * data.var(axis=0)
    assert np.all(np.diagonal(a.covs, axis1=1, axis2=2) >= floor * (1 - 1e-9))


def test_kmeans_pp_picks_distinct_data_points_deterministically():
    data = _three_blobs()[0]
    c1 = kmeans_pp(data, 5, np.random.default_rng(1))
    c2 = kmeans_pp(data, 5, np.random.default_rng(1))
    np.testing.assert_array_equal(c1, c2)
    assert len({tuple(c) for c in c1}) == 5
    assert all(any(np.array_equal(c, p) for p in data) for c in c1)


def test_gmr_of_one_gaussian_is_the_conditional_mean():
    rng = np.random.default_rng(2)
    M = rng.standard_normal((4, 4))
    cov = M @ M.T + np.eye(4)
    mean = rng.standard_normal(4)
    gmr = Regressor.from_gmm(GMM(np.ones(1), mean[None], cov[None]), n_in=2)
    x = rng.standard_normal((10, 2))
    expected = mean[2:] + (x - mean[:2]) @ np.linalg.solve(cov[:2, :2], cov[:2, 2:])
    np.testing.assert_allclose(gmr(x), expected, rtol=1e-12, atol=1e-12)


def test_regressor_is_the_mixture_of_linear_models():
    """The regression equals ``Σ_k h_k (A_k x + b_k)`` written out with the EM helpers."""
    data, _, _, _ = _three_blobs()
    gmm = fit_gmm(np.hstack([data, data[:, ::-1] ** 2 / 10.0]), 3, np.random.default_rng(0))
    reg = Regressor.from_gmm(gmm, n_in=2)
    x = np.random.default_rng(1).uniform(-30, 30, (200, 2))
    h = responsibilities(x, GMM(gmm.priors, gmm.means[:, :2], gmm.covs[:, :2, :2]))
    expected = np.einsum("nk,nko->no", h, reg.b[None] + np.einsum("koi,ni->nko", reg.A, x))
    np.testing.assert_allclose(reg.weights(x), h, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(reg(x), expected, rtol=1e-11, atol=1e-12)


def test_regressor_batch_equals_singles_to_the_bit():
    m = _fitted("gmr", "Multi_Models_4")
    x = np.random.default_rng(4).uniform(-60, 60, (33, 2))
    batch = m._gmr()(x)
    for k in range(len(x)):
        np.testing.assert_array_equal(m._gmr()(x[k : k + 1]), batch[k : k + 1])


def test_hyperparameters_are_stored_typed_and_numpy_numbers_accepted():
    m = GMR(n_components=np.int64(5), reg=0, seed=np.int64(2), subsample=3.0)
    assert m.get_params() == {"n_components": 5, "reg": 0.0, "seed": 2, "subsample": 3, "rest_weight": 0.03}
    assert [type(v) for v in m.get_params().values()] == [int, float, int, int, float]
    assert CLFDM(rho0=None).rho0 is None and CLFDM(rho0=2).rho0 == 2.0
    with pytest.raises(ConfigError, match=r"rho0 must be a number > 0 \(or None\), got -1"):
        CLFDM(rho0=-1)
    with pytest.raises(ConfigError, match="n_components"):
        GMR(n_components=float("nan"))


def test_bounds_must_name_hyperparameters():
    from armbench.methods.base import Method, Positive

    with pytest.raises(TypeError, match="gian"):

        class Typo(Method):
            bounds = {"gian": Positive()}  # noqa: RUF012

            def __init__(self, gain: float = 1.0) -> None:
                self._store_hyperparameters(locals())


def test_responsibilities_are_finite_far_from_the_data():
    data = _three_blobs()[0]
    gmm = fit_gmm(data, 3, np.random.default_rng(0))
    far = np.array([[1e6, -1e6], [0.0, 1e8], [-3e5, 2.0]])
    h = responsibilities(far, gmm)
    assert np.all(np.isfinite(h)) and np.allclose(h.sum(axis=1), 1.0)
    gmr = Regressor.from_gmm(
        GMM(gmm.priors, np.hstack([gmm.means, gmm.means]), np.tile(np.eye(4), (3, 1, 1))), 2
    )
    assert np.all(np.isfinite(gmr(far)))


# ----------------------------------------------------------------------------- contract
@pytest.mark.parametrize("method", METHODS)
def test_registered(method):
    assert get_method(method) is METHODS[method]
    assert METHODS[method].hyperparameters()["seed"] == 0


@pytest.mark.parametrize("method", METHODS)
def test_batch_equals_singles(method):
    m = _fitted(method, "Multi_Models_4")
    rng = np.random.default_rng(3)
    x = rng.uniform(-40, 40, (16, 2))
    target = rng.uniform(-5, 5, (16, 2))
    batch = m.velocity(x, target, 0.3)
    assert batch.shape == (16, 2)
    singles = np.vstack([m.velocity(x[k : k + 1], target[k : k + 1], 0.3) for k in range(16)])
    np.testing.assert_allclose(batch, singles, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_field_moves_with_the_target(method):
    m = _fitted(method, "Angle")
    x = np.array([[-20.0, 5.0], [-8.0, -2.0], [3.0, 30.0]])
    shift = np.array([[12.0, -7.0], [-3.0, 4.0], [0.5, 0.5]])
    np.testing.assert_allclose(
        m.velocity(x + shift, shift, 0.0), m.velocity(x, np.zeros_like(x), 0.0), rtol=1e-9, atol=1e-9
    )


@pytest.mark.parametrize("method", METHODS)
def test_fitting_is_deterministic_under_a_seed(method):
    shape = load_dataset()["Angle"]
    cls = METHODS[method]
    a, b = cls(seed=5).fit(shape), cls(seed=5).fit(shape)
    for key in cls.state_keys:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


@pytest.mark.parametrize("method", METHODS)
def test_save_load_round_trip(method, tmp_path):
    m = _fitted(method, "Multi_Models_4")
    loaded = load_method(m.save(tmp_path / f"{method}.npz"))
    assert isinstance(loaded, METHODS[method])
    assert loaded.get_params() == m.get_params()
    x = np.random.default_rng(0).uniform(-60, 60, (50, 2))
    target = np.zeros_like(x)
    np.testing.assert_array_equal(loaded.velocity(x, target, 0.0), m.velocity(x, target, 0.0))


@pytest.mark.parametrize("method", METHODS)
def test_velocity_before_fit_raises(method):
    with pytest.raises(MethodError, match="before fit"):
        METHODS[method]().velocity(np.zeros((1, 2)), np.zeros((1, 2)), 0.0)


@pytest.mark.parametrize(
    ("method", "hyper"),
    [
        ("gmr", {"n_components": 0}),
        ("gmr", {"reg": -1.0}),
        ("gmr", {"subsample": 0}),
        ("gmr", {"rest_weight": -0.1}),
        ("seds", {"n_components": 0}),
        ("seds", {"reg": 0.0}),
        ("seds", {"min_rate": 0.0}),
        ("seds", {"target_rate": -1.0}),
        ("seds", {"target_radius": 0.0}),
        ("seds", {"max_iter": 0}),
        ("clfdm", {"n_asym": -1}),
        ("clfdm", {"rho0": 0.0}),
        ("clfdm", {"kappa0": -1.0}),
        ("clfdm", {"target_radius": -2.0}),
    ],
)
def test_bad_hyperparameters_raise(method, hyper):
    with pytest.raises(ConfigError):
        METHODS[method](**hyper)


# ----------------------------------------------------------------------------- stability
@pytest.mark.parametrize("name", FAST_SHAPES)
def test_seds_matrices_are_stable_by_construction(name):
    m = _fitted("seds", name)
    sym = m.A + np.swapaxes(m.A, 1, 2)
    assert np.all(np.linalg.eigvalsh(sym) <= -2 * m.min_rate * (1 - 1e-9))
    shape = load_dataset()[name]
    e = _polar_grid(3 * shape.span)
    v = m.velocity(e, np.zeros_like(e), 0.0)
    # eᵀė ≤ −ε‖e‖²: the distance to the target shrinks at least at the rate ε everywhere
    assert np.all(np.sum(e * v, axis=1) <= -m.min_rate * np.sum(e * e, axis=1) * (1 - 1e-9))


@pytest.mark.parametrize("name", FAST_SHAPES)
def test_clfdm_energy_decreases_at_least_by_rho(name):
    m = _fitted("clfdm", name)
    shape = load_dataset()[name]
    e = _polar_grid(3 * shape.span)
    V = energy(e, m.P0, m.P, m.mu)
    assert np.all(V > 0) and energy(np.zeros((1, 2)), m.P0, m.P, m.mu)[0] == 0.0
    v = m.velocity(e, np.zeros_like(e), 0.0)
    dV = np.sum(energy_gradient(e, m.P0, m.P, m.mu) * v, axis=1)
    # V̇ ≤ −ρ(e), and ρ(e) ≥ 2εV(e): V decays at least as exp(−2εt) everywhere
    rho = m.margin(e)
    assert np.all(dV <= -rho + 1e-9 * np.abs(dV).max())
    assert np.all(rho >= 2 * m.min_rate * V * (1 - 1e-9))
    assert np.all(rho >= m.rho0_ * (1 - np.exp(-m.kappa0_ * np.sum(e * e, axis=1))))


@pytest.mark.parametrize("method", STABLE)
def test_target_is_a_fixed_point(method):
    m = _fitted(method, "Khamesh")
    target = np.array([[0.0, 0.0], [12.0, -7.0]])
    np.testing.assert_array_equal(m.velocity(target, target, 0.0), 0.0)


# ----------------------------------------------------------------------------- behaviour
@pytest.mark.parametrize("method", STABLE)
@pytest.mark.parametrize("name", FAST_SHAPES)
def test_arrives_from_demo_and_displaced_starts(method, name):
    _check_arrival(method, name)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", FAST_SHAPES)
def test_follows_demonstrations_better_than_linear(method, name):
    shape = load_dataset()[name]
    assert mean_path_rmse(_fitted(method, name), shape) < mean_path_rmse(Linear().fit(shape), shape)


# ----------------------------------------------------------------------------- every shape
@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ALL_SHAPES)
def test_every_shape_fits_in_time(method, name):
    m = _fitted(method, name)
    assert _FIT_SECONDS[method, name] < 60.0
    x = np.array([d.start for d in load_dataset()[name].demos])
    assert np.all(np.isfinite(m.velocity(x, np.zeros_like(x), 0.0)))


@pytest.mark.slow
@pytest.mark.parametrize("method", STABLE)
@pytest.mark.parametrize("name", ALL_SHAPES)
def test_every_shape_arrives(method, name):
    _check_arrival(method, name)


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_beats_linear_on_at_least_25_of_30_shapes(method):
    data = load_dataset()
    wins = [
        name
        for name in ALL_SHAPES
        if mean_path_rmse(_fitted(method, name), data[name])
        < mean_path_rmse(Linear().fit(data[name]), data[name])
    ]
    assert len(wins) >= 25, f"{method} beats linear only on {len(wins)}: {wins}"
