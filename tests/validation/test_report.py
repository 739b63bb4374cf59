"""``v15 report``: the pipeline plan -> setpoint files -> execution ->
measurement -> table, its JSON shape and row order, its files, and reuse of
planned files. The planning is the ``smoke`` profile (budgets of 2 model
runs) and the execution the in-process engine, to keep it to seconds."""

from __future__ import annotations

import json

import pytest

from v15hil.cli import main as v15

ROWS = ["initial", "three-stage time domain", "five-stage time domain", "phase space"]
KEYS = ["trajectory", "model_energy_J", "model_reduction_pct", "evaluations",
        "measured_energy_J", "measured_reduction_pct"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from planner.validation.report import build_report

    out = tmp_path_factory.mktemp("report")
    return build_report(out, profile="smoke", engine="inprocess", workers=1), out


def test_rows_in_order_with_the_issue_keys(report):
    r, _ = report
    rows = r.as_dict()["rows"]
    assert [x["trajectory"] for x in rows] == ROWS
    for x in rows:
        assert set(KEYS) <= set(x)
        assert x["measured_energy_J"] > 0 and x["model_energy_J"] > 0
    first = rows[0]
    assert first["model_reduction_pct"] == 0.0 and first["measured_reduction_pct"] == 0.0
    assert first["evaluations"] == 1
    for x in rows[1:]:
        assert x["model_reduction_pct"] == pytest.approx(
            100 * (first["model_energy_J"] - x["model_energy_J"]) / first["model_energy_J"])
        assert x["measured_reduction_pct"] == pytest.approx(
            100 * (first["measured_energy_J"] - x["measured_energy_J"]) / first["measured_energy_J"])
    # the initial pick and place, executed as planned: 3736.6 J in the model over
    # its window (20 s and the 1 s settling allowance), and its measurement
    # within 1 % of it (regeneration plays no part: joint 2 holds)
    assert first["model_energy_J"] == pytest.approx(3736.61, abs=0.1)
    assert first["measured_energy_J"] == pytest.approx(first["model_energy_J"], rel=0.01)
    # every row's verdict, its end and its energy's parts are in the table
    for x in rows:
        assert x["admissible"] == x["move_ended"] and len(x["final_error_rad"]) == 3
        assert abs(x["quantisation_J"]) <= x["quantisation_bound_J"]
    assert first["admissible"] and 20.0 < first["settling_time_s"] < 21.0


def test_files_of_the_report(report):
    from station.recording.mcap_reader import read_recording
    from controller.setpoint_file import read_setpoints

    r, out = report
    for key in ("initial", "time3", "time5", "phase"):
        h = read_setpoints(out / "setpoints" / f"{key}.sp").header
        assert "energy_estimate_J" in h and "evaluations" in h and "method" in h
        assert read_recording(out / "recordings" / f"{key}.mcap").complete
    for name in ("energy", "joints", "phase", "currents", "energy_time"):
        assert (out / "plots" / f"{name}.png").stat().st_size > 1000
    md = (out / "report.md").read_text()
    assert md.startswith("| trajectory | model energy (J) | reduction (%) | evaluations | "
                         "measured energy (J) | reduction (%) |")
    assert json.loads((out / "report.json").read_text())["rows"][0]["trajectory"] == "initial"


def test_reuse_takes_the_planned_files(report, capsys):
    r, out = report
    assert v15(["report", "--out", str(out), "--reuse", "--engine", "inprocess", "--json",
                "--no-plots"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [x["trajectory"] for x in d["rows"]] == ROWS
    before = r.as_dict()["rows"]
    for a, b in zip(before, d["rows"]):
        assert b["model_energy_J"] == pytest.approx(a["model_energy_J"])
        assert b["evaluations"] == a["evaluations"]
        assert b["measured_energy_J"] == pytest.approx(a["measured_energy_J"])   # deterministic
        assert b["recording"] != a["recording"]          # beside the first, not over it


def test_report_refuses_a_bad_truth_before_planning(tmp_path, capsys):
    assert v15(["report", "--out", str(tmp_path / "r"), "--truth", "nothing.toml"]) == 2
    assert "truth" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_an_earlier_report_is_never_overwritten(report, capsys):
    r, out = report
    before = {p.name: p.stat().st_mtime_ns for p in (out / "recordings").iterdir()}
    assert v15(["report", "--out", str(out), "--engine", "inprocess"]) == 2
    assert "holds the recordings of an earlier report" in capsys.readouterr().err
    after = {p.name: p.stat().st_mtime_ns for p in (out / "recordings").iterdir()}
    assert after == before
