"""``v15 plan --method mdp-...`` and ``v15 study random-starts`` end to end
(in process): JSON fields, figures, and bad options refused in one line."""

import json

import pytest

from v15hil.cli import main


def run_json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_plan_mdp_time_json_has_passes_and_grid(capsys, tmp_path):
    out = run_json(capsys, ["plan", "single-link-min-energy", "--method", "mdp-time",
                            "--executor", "serial", "--json", "--quiet",
                            "--out", str(tmp_path / "slme.txt")])
    for key in ("method", "energy_J", "cost", "evaluations", "wall_s", "admissible",
                "passes", "grid", "setpoints"):
        assert key in out
    assert out["method"] == "mdp-time" and out["representation"] == "c2"
    assert out["grid"][0]["stages"] == 5 and out["grid"][0]["points_per_joint"] == 3
    assert out["passes"] and out["passes"][-1]["action"] == "stop"
    assert out["energy_J"] < out["initial_energy_J"]


def test_plan_mdp_time_and_phase_writes_the_figures(capsys, tmp_path):
    out = run_json(capsys, ["plan", "single-link-min-energy", "--method", "mdp-time+phase",
                            "--executor", "serial", "--json", "--quiet",
                            "--plot", str(tmp_path)])
    assert out["representation"] == "phase"
    assert [g["kind"] for g in out["grid"]] == ["time", "phase"]
    assert {p["method"] for p in out["passes"]} == {"mdp-time", "mdp-phase"}
    names = sorted(p.rsplit("/", 1)[-1] for p in out["figures"])
    assert names == ["passes.png", "phase_space.png", "time_history.png"]
    for p in out["figures"]:
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv, message", [
    (["--method", "mdp-time", "--workers", "0"], "--workers"),
    (["--method", "mdp-time", "--executor", "dask"], "--scheduler"),
    (["--method", "mdp-time", "--representation", "c1"], "--representation"),
    (["--method", "mdp-time", "--points", "4"], "odd"),
    (["--method", "mdp-time", "--stages", "3,x"], "--stages"),
])
def test_bad_options_exit_2_with_one_line(capsys, argv, message):
    assert main(["plan", "single-link-min-energy", "--quiet"] + argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err


def test_unknown_method_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["plan", "three-link", "--method", "simplex"])
    assert exc.value.code == 2 and "invalid choice: 'simplex'" in capsys.readouterr().err


def test_random_start_study_json_and_histogram(capsys, tmp_path):
    out = run_json(capsys, ["study", "random-starts", "three-link", "--n", "2",
                            "--methods", "powell,mdp+powell", "--max-evaluations", "150",
                            "--executor", "serial", "--json", "--plot", str(tmp_path)])
    assert out["starts"] == 2 and len(out["runs"]) == 2
    for m in ("powell", "mdp+powell"):
        st = out["methods"][m]
        assert st["min_energy_J"] <= st["median_energy_J"] <= st["max_energy_J"]
        assert 0 < st["mean_evaluations"] <= (150 if m == "powell" else 300)
    assert out["figures"][0].endswith("random_starts.png")
