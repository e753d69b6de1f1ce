"""NiVF: the Lyapunov-constrained ELM arrives, follows the demonstrations, and round-trips.

The default run covers three shapes (one of them a ``Multi_Models`` set); ``-m slow`` runs every
LASA shape. Arrival is checked with the benchmark's own kinematic simulator (explicit Euler at the
shape's ``dt``, the end rule of SPEC §4.3) on the ``none`` and ``start`` scenarios.
"""

from __future__ import annotations

import time
from functools import cache

import numpy as np
import pytest

from armbench.data import load_dataset
from armbench.errors import ConfigError, MethodError
from armbench.methods.base import get_method, load_method
from armbench.methods.linear import Linear
from armbench.methods.nivf import LYAPUNOV_CANDIDATES, NiVF
from tests.closed_loop import arrived, mean_path_rmse, run

FAST_SHAPES = ("Angle", "Sshape", "Multi_Models_1")
ALL_SHAPES = tuple(load_dataset())
N_DISPLACED = 100


@cache
def _fitted(name: str, **hyper) -> NiVF:
    return NiVF(**hyper).fit(load_dataset()[name])


def _check_arrival(name: str, lyapunov: str = "quadratic") -> None:
    shape = load_dataset()[name]
    m = _fitted(name, lyapunov=lyapunov)
    demo_starts = run(m, shape, "none", len(shape.demos))
    assert all(arrived(o) for o in demo_starts), [o.reason for o in demo_starts]
    displaced = run(m, shape, "start", N_DISPLACED)
    rate = np.mean([arrived(o) for o in displaced])
    assert rate >= 0.99, f"{name}: {rate:.0%} of displaced starts arrive"


def _check_lyapunov(name: str, lyapunov: str = "quadratic") -> None:
    """``V̇ < 0`` on a dense polar grid over the constrained disc (excluding the target)."""
    shape = load_dataset()[name]
    m = _fitted(name, lyapunov=lyapunov)
    r = m.scale * m.region * np.geomspace(1e-3, 1.0, 60)
    a = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    e = (r[:, None, None] * np.stack([np.cos(a), np.sin(a)], axis=-1)[None]).reshape(-1, 2)
    target = np.tile(shape.target, (len(e), 1))
    v = m.velocity(target + e, target, 0.0)
    assert np.all(np.einsum("kd,de,ke->k", e, m.P, v) < 0)


# ----------------------------------------------------------------------------- behaviour
@pytest.mark.parametrize("name", FAST_SHAPES)
def test_arrives_from_demo_and_displaced_starts(name):
    _check_arrival(name)


@pytest.mark.parametrize("name", FAST_SHAPES)
def test_follows_demonstrations_better_than_linear(name):
    shape = load_dataset()[name]
    assert mean_path_rmse(_fitted(name), shape) < mean_path_rmse(Linear().fit(shape), shape)


@pytest.mark.parametrize("name", FAST_SHAPES)
def test_lyapunov_function_decreases_over_the_region(name):
    _check_lyapunov(name)


def test_target_is_a_fixed_point_and_the_field_moves_with_the_target():
    m = _fitted("Angle")
    target = np.array([[0.0, 0.0], [12.0, -7.0]])
    np.testing.assert_allclose(m.velocity(target, target, 0.0), 0.0, atol=1e-9)
    x = np.array([[-20.0, 5.0], [-8.0, -2.0]])
    shifted = m.velocity(x + target, target, 0.0)
    np.testing.assert_allclose(shifted, m.velocity(x, np.zeros((2, 2)), 0.0), rtol=1e-12, atol=1e-12)


def test_learned_candidate_arrives_and_is_positive_definite():
    shape = load_dataset()["WShape"]
    m = NiVF(lyapunov="learned").fit(shape)
    assert np.all(np.linalg.eigvalsh(m.P) >= 1.0 - 1e-12)
    out = run(m, shape, "none", len(shape.demos)) + run(m, shape, "start", 21)
    assert all(arrived(o) for o in out)


# ----------------------------------------------------------------------------- contract
def test_batch_equals_singles():
    m = _fitted("Multi_Models_1")
    rng = np.random.default_rng(3)
    x = rng.uniform(-40, 40, (16, 2))
    target = rng.uniform(-5, 5, (16, 2))
    batch = m.velocity(x, target, 0.3)
    assert batch.shape == (16, 2)
    singles = np.vstack([m.velocity(x[k : k + 1], target[k : k + 1], 0.3) for k in range(16)])
    np.testing.assert_allclose(batch, singles, rtol=1e-12, atol=1e-12)


def test_velocity_is_the_network():
    """``velocity``'s own tanh agrees with the network ``s · f(e / s)`` that fitting uses."""
    m = _fitted("Multi_Models_1")
    x = np.random.default_rng(5).uniform(-80, 80, (300, 2))
    target = np.random.default_rng(6).uniform(-5, 5, (300, 2))
    expected = m.scale * m._field((x - target) / m.scale)
    np.testing.assert_allclose(m.velocity(x, target, 0.0), expected, rtol=1e-12, atol=1e-12)


def test_reset_is_a_no_op():
    m = _fitted("Angle")
    x, target = np.array([[-30.0, 10.0]]), np.zeros((1, 2))
    before = m.velocity(x, target, 0.0)
    m.reset(x, target)
    np.testing.assert_array_equal(m.velocity(x, target, 5.0), before)


def test_save_load_round_trip(tmp_path):
    m = _fitted("Sshape")
    loaded = load_method(m.save(tmp_path / "nivf.npz"))
    assert isinstance(loaded, NiVF)
    assert loaded.get_params() == m.get_params()
    assert loaded.fit_info == m.fit_info
    x = np.random.default_rng(0).uniform(-60, 60, (50, 2))
    target = np.zeros_like(x)
    np.testing.assert_array_equal(loaded.velocity(x, target, 0.0), m.velocity(x, target, 0.0))


def test_fitting_is_deterministic_and_seeded():
    shape = load_dataset()["Angle"]
    a, b = NiVF(seed=3).fit(shape), NiVF(seed=3).fit(shape)
    np.testing.assert_array_equal(a.W_out, b.W_out)
    assert not np.array_equal(NiVF(seed=4).fit(shape).W_in, a.W_in)


def test_registered_under_nivf():
    assert get_method("nivf") is NiVF
    assert NiVF.hyperparameters()["n_hidden"] == 100


@pytest.mark.parametrize(
    "hyper",
    [
        {"n_hidden": 1},
        {"reg": -1.0},
        {"delta": 0.0},
        {"delta_target": -2.0},
        {"region": 0.5},
        {"slope": (3.0, 1.0)},
        {"refine_rounds": -1},
        {"lyapunov": "cubic"},
    ],
)
def test_bad_hyperparameters_raise(hyper):
    with pytest.raises(ConfigError):
        NiVF(**hyper)


def test_unknown_solver_names_the_installed_ones():
    with pytest.raises(ConfigError, match="installed"):
        NiVF(solver="no-such-solver").fit(load_dataset()["Angle"])


def test_velocity_before_fit_raises():
    with pytest.raises(MethodError, match="before fit"):
        NiVF().velocity(np.zeros((1, 2)), np.zeros((1, 2)), 0.0)


# ----------------------------------------------------------------------------- every shape
@pytest.mark.slow
@pytest.mark.parametrize("lyapunov", LYAPUNOV_CANDIDATES)
@pytest.mark.parametrize("name", ALL_SHAPES)
def test_every_shape_fits_fast_and_arrives(name, lyapunov):
    tic = time.perf_counter()
    _fitted(name, lyapunov=lyapunov)
    assert time.perf_counter() - tic < 60.0
    _check_arrival(name, lyapunov)
    _check_lyapunov(name, lyapunov)


@pytest.mark.slow
@pytest.mark.parametrize("lyapunov", LYAPUNOV_CANDIDATES)
def test_beats_linear_on_at_least_25_of_30_shapes(lyapunov):
    data = load_dataset()
    wins = [
        name
        for name in ALL_SHAPES
        if mean_path_rmse(_fitted(name, lyapunov=lyapunov), data[name])
        < mean_path_rmse(Linear().fit(data[name]), data[name])
    ]
    assert len(wins) >= 25, f"NiVF ({lyapunov}) beats linear only on {wins}"
