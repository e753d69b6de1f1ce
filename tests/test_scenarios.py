"""Scenario parameter draws (SPEC §4.1–4.2)."""

from __future__ import annotations

import numpy as np
import pytest

from armbench.errors import ConfigError, UnknownNameError
from armbench.scenarios import PUSH_DURATION, SCENARIOS, draw_params, list_scenarios

N = 4000


def _draws(shape, scenario, seed=0, n=N):
    return [draw_params(shape, scenario, i, seed) for i in range(n)]


def test_scenarios_are_none_and_the_papers_four():
    assert list_scenarios() == ["none", "start", "push", "continuous-push", "moving-target"]


@pytest.mark.parametrize("scenario", ["start", "push"])
def test_amplitude_is_normal_around_a_tenth_of_the_span(lasa, scenario):
    shape = lasa["Sine"]
    a = np.array([p.amplitude for p in _draws(shape, scenario)])
    l = shape.span
    se = 0.05 * l / np.sqrt(N)
    assert abs(a.mean() - 0.1 * l) < 4 * se
    assert a.std() == pytest.approx(0.05 * l, rel=0.05)
    assert (a < 0).any()  # negative draws are kept as drawn


@pytest.mark.parametrize("scenario", ["continuous-push", "moving-target"])
def test_speed_amplitude_and_interval(lasa, scenario):
    shape = lasa["GShape"]
    ps = _draws(shape, scenario)
    b = np.array([p.speed for p in ps])
    vbar = shape.library_speed
    assert abs(b.mean() - 0.5 * vbar) < 4 * 0.25 * vbar / np.sqrt(N)
    assert b.std() == pytest.approx(0.25 * vbar, rel=0.05)
    tp = np.array([p.t_p for p in ps]) / shape.mean_duration
    td = np.array([p.duration for p in ps]) / shape.mean_duration
    assert tp.min() >= 0 and tp.max() <= 1 and abs(tp.mean() - 0.5) < 0.02
    assert td.min() >= 0.1 and td.max() <= 0.3 and abs(td.mean() - 0.2) < 0.005


def test_push_timing_and_duration(lasa):
    shape = lasa["Angle"]
    ps = _draws(shape, "push", n=1000)
    assert all(p.duration == PUSH_DURATION for p in ps)
    tp = np.array([p.t_p for p in ps])
    assert tp.min() >= 0 and tp.max() <= shape.mean_duration


def test_directions_are_unit_and_cover_the_circle(lasa):
    u = np.array([p.direction for p in _draws(lasa["Angle"], "start")])
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0)
    angles = np.arctan2(u[:, 1], u[:, 0])
    counts, _ = np.histogram(angles, bins=8, range=(-np.pi, np.pi))
    assert counts.min() > 0.05 * N  # every octant is drawn (a square's diagonals are likelier)


def test_reference_demo_is_k_mod_7(lasa):
    shape = lasa["Angle"]
    assert [draw_params(shape, "none", k).demo for k in range(9)] == [0, 1, 2, 3, 4, 5, 6, 0, 1]


def test_same_seed_same_params_different_seed_different(lasa):
    shape = lasa["Angle"]
    for sc in SCENARIOS:
        assert draw_params(shape, sc, 5, seed=1) == draw_params(shape, sc, 5, seed=1)
        if sc != "none":
            assert draw_params(shape, sc, 5, seed=1) != draw_params(shape, sc, 5, seed=2)
            assert draw_params(shape, sc, 5) != draw_params(shape, sc, 6)
    # a trial's draw does not depend on what else was drawn before
    later = draw_params(shape, "push", 42)
    _draws(shape, "push", n=50)
    assert draw_params(shape, "push", 42) == later


def test_bad_names_and_indices(lasa):
    with pytest.raises(UnknownNameError, match="Did you mean 'push'"):
        draw_params(lasa["Angle"], "psuh", 0)
    with pytest.raises(ConfigError):
        draw_params(lasa["Angle"], "push", -1)
