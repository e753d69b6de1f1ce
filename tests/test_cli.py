"""The command line: a thin layer over the library (issue 2, item 8)."""

from __future__ import annotations

import json

import pytest

from armbench.cli import main


def test_shapes(capsys):
    assert main(["shapes"]) == 0
    out = capsys.readouterr().out
    assert "30 shapes" in out and "Multi_Models_4" in out


def test_methods_and_scenarios(capsys):
    assert main(["methods"]) == 0
    assert "linear" in capsys.readouterr().out
    assert main(["scenarios"]) == 0
    assert "moving-target" in capsys.readouterr().out


def test_trial_prints_params_and_measures(capsys, tmp_path):
    out_csv = tmp_path / "traj.csv"
    assert main(["trial", "--method", "linear", "--shape", "Sine", "--scenario", "push",
                 "--index", "2", "--out", str(out_csv)]) == 0
    out = capsys.readouterr().out
    assert "status ok" in out and "amplitude=" in out and "path_rmse" in out
    assert out_csv.read_text().startswith("t,x,y,vx,vy")


def test_trial_json(capsys):
    assert main(["trial", "--shape", "Angle", "--scenario", "start", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["status"] == "ok" and "path_rmse" in data["measures"]


@pytest.mark.parametrize(
    ("args", "message"),
    [(["trial", "--shape", "Angel"], "Did you mean 'Angle'"),
     (["trial", "--method", "dmpp"], "unknown method"),
     (["trial", "--scenario", "puhs"], "Did you mean 'push'"),
     (["run", "--shapes", "Sinee", "--trials", "1", "--sim", "kinematic"], "Did you mean"),
     (["trial", "--param", "nodot=3"], "METHOD.KEY=VALUE")],
)
def test_bad_names_are_clear_errors(capsys, args, message):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_run_writes_a_run_directory_and_export(capsys, tmp_path):
    out = tmp_path / "run"
    assert main(["run", "--methods", "linear", "--shapes", "Angle", "--trials", "2", "--sim",
                 "kinematic", "--out", str(out), "--workers", "1", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "10 trials (0 failed)" in text and "path_rmse" in text
    assert main(["export", str(out), "-o", str(tmp_path / "r.csv")]) == 0
    assert (tmp_path / "r.csv").read_text().count("\n") == 11
