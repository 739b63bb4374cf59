"""``v15 evaluate`` and ``v15 plan`` end to end (in process)."""

import io
import json

import pytest

from planner.cli import ProgressLine
from controller.setpoint_file import read_setpoints
from v15hil.cli import main


def run_json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_evaluate_json(capsys):
    out = run_json(capsys, ["evaluate", "three-link", "--json"])
    assert {"energy_J", "cost", "admissible", "duration_s", "peak_torque_Nm"} <= set(out)
    assert out["evaluations"] == 1 and out["duration_s"] == 10.0 and out["admissible"]


def test_evaluate_phase_representation(capsys):
    out = run_json(capsys, ["evaluate", "v15-pick-place", "--representation", "phase", "--json"])
    assert out["representation"] == "phase" and "peak_current_A" in out
    assert out["duration_s"] == 20.0 and out["energy_J"] > 0


def test_plan_writes_the_setpoint_file(capsys, tmp_path):
    target = tmp_path / "slme.txt"
    out = run_json(capsys, ["plan", "single-link-min-energy", "--method", "powell",
                            "--representation", "c2", "--max-evaluations", "60",
                            "--out", str(target), "--json", "--quiet"])
    for key in ("method", "representation", "initial_energy_J", "energy_J", "cost",
                "duration_s", "evaluations", "wall_s", "admissible", "setpoints"):
        assert key in out
    assert out["method"] == "powell" and out["evaluations"] <= 60
    assert out["energy_J"] <= out["initial_energy_J"]
    sp = read_setpoints(target)
    assert sp.robot == "single-link" and sp.period == 0.01
    assert sp.header["energy_estimate_J"] == pytest.approx(out["energy_J"])
    assert sp.header["problem"]["name"] == "single-link-min-energy"
    assert sp.header["representation"] == "c2" and sp.header["method"] == "powell"
    assert sp.q[0, 0] == 0.0 and sp.q[-1, 0] == pytest.approx(1.57)


def test_bad_problem_exits_2_with_one_line(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[problem]\nname = 'x'\n")
    assert main(["evaluate", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "[problem].robot: missing" in err


def test_progress_line():
    class FakeEvaluator:
        evaluations, wall_s, best = 12, 3.5, None

    stream = io.StringIO()
    ProgressLine("plan x", stream, every_s=0.0)(FakeEvaluator())
    assert stream.getvalue().startswith("plan x: 12 evaluations")
