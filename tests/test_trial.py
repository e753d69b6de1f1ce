"""One trial, one call; the serial run; the row schema (issue 2, items 3 and 7)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import armbench
from armbench.errors import ConfigError, MethodError, UnknownNameError
from armbench.measures import MEASURE_KEYS
from armbench.trial import ROW_COLUMNS, TrialResult


class PlainMethod:
    """A user's method with no armbench base class: a slow linear attractor."""

    def fit(self, shape):
        self.k = 2.0

    def reset(self, start, target):
        pass

    def velocity(self, x, target, t):
        return -self.k * (x - target)


def test_run_trial_returns_status_params_trajectory_measures(lasa):
    r = armbench.run_trial("linear", "Angle", "push", 3)
    assert isinstance(r, TrialResult)
    assert r.status == "ok" and r.reason == ""
    assert set(r.params) == {"demo", "amplitude", "direction", "t_p", "duration"}
    assert r.params["demo"] == 3
    assert isinstance(r.trajectory, armbench.Trajectory) and len(r.trajectory) > 10
    assert set(MEASURE_KEYS) <= set(r.measures)
    assert r.measures["target_error"] < 1.0
    assert r.measures["compute_ms"] > 0
    assert r.key.protocol == armbench.PROTOCOL_VERSION
    assert r.fingerprint == lasa.fingerprint


def test_same_seed_same_result_different_seed_different():
    a = armbench.run_trial("linear", "Sine", "continuous-push", 2, seed=4)
    b = armbench.run_trial("linear", "Sine", "continuous-push", 2, seed=4)
    c = armbench.run_trial("linear", "Sine", "continuous-push", 2, seed=5)
    assert a.params == b.params and a.trajectory == b.trajectory
    assert a.params != c.params
    assert not np.array_equal(a.trajectory.pos[-50:], c.trajectory.pos[-50:]) or \
        len(a.trajectory) != len(c.trajectory)


def test_user_method_without_base_class_runs(lasa):
    r = armbench.run_trial(PlainMethod(), lasa["Angle"], "start", 1)
    assert r.key.method.endswith(":PlainMethod")
    assert r.status in ("ok", "timed_out")


def test_method_by_module_path():
    r = armbench.run_trial("tests.faulty:Slow", "Angle", "none", 0)
    assert r.key.method == "tests.faulty:Slow"
    assert r.status == "ok"


class Raises(PlainMethod):
    def velocity(self, x, target, t):
        raise RuntimeError("no velocity today")


class NaNs(PlainMethod):
    def velocity(self, x, target, t):
        return np.full_like(x, np.nan)


class Wrong(PlainMethod):
    def velocity(self, x, target, t):
        return np.zeros(3)


class FitFails(PlainMethod):
    def fit(self, shape):
        raise ValueError("cannot learn this")


@pytest.mark.parametrize(
    ("method", "reason"),
    [(Raises, "velocity raised RuntimeError: no velocity today"), (NaNs, "NaN"),
     (Wrong, "shape (3,)"), (FitFails, "fit raised ValueError: cannot learn this")],
)
def test_bad_methods_fail_their_trial_with_the_reason(method, reason):
    r = armbench.run_trial(method, "Angle", "none", 0)
    assert r.status == "failed"
    assert reason in r.reason
    assert all(math.isnan(r.measures[k]) for k in MEASURE_KEYS)


def test_serial_run_goes_on_after_failures():
    df = armbench.run(methods=[Raises, "linear"], shapes="Angle", scenarios="none,start",
                      trials=3)
    assert list(df.columns) == list(ROW_COLUMNS)
    assert len(df) == 2 * 2 * 3
    bad = df[df["method"].str.endswith(":Raises")]
    assert (bad["status"] == "failed").all()
    good = df[df["method"] == "linear"]
    assert (good["status"] == "ok").all()
    assert good["path_rmse"].notna().all()


def test_run_rows_match_run_trial():
    df = armbench.run(methods="linear", shapes="Sine", scenarios="moving-target", trials=3)
    for _, row in df.iterrows():
        r = armbench.run_trial("linear", "Sine", "moving-target", int(row["index"]))
        assert r.measures["path_rmse"] == pytest.approx(row["path_rmse"])
        assert r.params["speed"] == row["speed"]


def test_unknown_names_are_errors_with_suggestions():
    with pytest.raises(UnknownNameError, match="Did you mean 'linear'"):
        armbench.run(methods="linaer", trials=1)
    with pytest.raises(UnknownNameError, match="Did you mean 'Sine'"):
        armbench.run(shapes="Sien", trials=1)
    with pytest.raises(UnknownNameError, match="scenario"):
        armbench.run(scenarios="pushh", trials=1)
    with pytest.raises(ConfigError):
        armbench.run(trials=0)
    with pytest.raises(MethodError, match="cannot import"):
        armbench.get_method("no_such_module:Thing")


def test_registry_and_hyperparameters():
    assert armbench.list_methods()[0] == "linear"
    cls = armbench.get_method("linear")
    m = cls(gain=3.0)
    assert m.get_params() == {"gain": 3.0}
    with pytest.raises(ConfigError, match="valid: gain"):
        armbench.make_method("linear", gainz=1)


def test_trained_module_round_trip(tmp_path, lasa):
    m = armbench.get_method("linear")().fit(lasa["Angle"])
    path = m.save(tmp_path / "linear.npz")
    back = armbench.load_method(path)
    x = np.array([[10.0, 5.0], [-3.0, 2.0]])
    np.testing.assert_array_equal(back.velocity(x, np.zeros((2, 2)), 0.0),
                                  m.velocity(x, np.zeros((2, 2)), 0.0))


def test_row_is_flat_and_complete():
    row = armbench.run_trial("linear", "Angle", "start", 0).row()
    assert list(row) == list(ROW_COLUMNS)
    frame = pd.DataFrame([row])
    assert frame["amplitude"].notna().all() and frame["t_p"].isna().all()


def test_parse_methods_expands_checks_and_passes_objects_through():
    from armbench.methods import list_methods, parse_methods
    from armbench.methods.linear import Linear

    assert parse_methods("all") == parse_methods(None) == list_methods()
    assert parse_methods(" dmp, gmr ,") == ["dmp", "gmr"]
    assert parse_methods("tests.faulty:RaiseInFit") == ["tests.faulty:RaiseInFit"]  # imported when made
    inst = Linear()
    assert parse_methods([Linear, inst, "seds"]) == [Linear, inst, "seds"]
    with pytest.raises(UnknownNameError, match="Did you mean 'promp'"):
        parse_methods("linear,pormp")
    with pytest.raises(ConfigError, match="no method"):
        parse_methods(" , ")
