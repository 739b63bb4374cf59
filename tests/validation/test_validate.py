"""``v15 validate``: the comparison with the file's model estimate, the truth
plants (the mismatch moves the measured energy the way an independent model
says), the four-process run, and bad input refused before anything moves."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner.energy_inverse import InverseDynamicsModel
from planner.splines import c2_cubic
from planner.trajectory import TimeDomainTrajectory
from planner.validation.truth import load_truth
from planner.validation.validate import validate
from v15hil.cli import main as v15
from v15base.errors import UserError

from .conftest import PERIOD, Q_START, cosine_move


def rest_to_rest(dq, seconds):
    return TimeDomainTrajectory(c2_cubic([0.0, 1.0], [Q_START, Q_START + np.asarray(dq)]), seconds)


def file_of(traj, setpoint_file, name, **header):
    sp = traj.setpoints(PERIOD)
    return setpoint_file(sp.t, sp.q, name, **header)


@pytest.mark.parametrize("dq, seconds", [
    ([1.0, -0.6, 0.4], 4.0),        # every joint slides: inverse dynamics applies
    ([0.6, 0.0, 0.0], 3.0),         # joint 2 held: the lighter link 3 needs less holding current
])
def test_mismatch_moves_the_measured_energy_as_inverse_dynamics_predicts(
        setpoint_file, tmp_path, dq, seconds):
    """The mismatch truth (link 3 of 28.5 kg, the improved friction model)
    against the nominal plant. The expected direction comes from an
    independent model: pinocchio inverse dynamics of the same trajectory on
    both robots, with the real robot's energy formula."""
    traj = rest_to_rest(dq, seconds)
    predicted = {r: InverseDynamicsModel(r, measure="measured").evaluate(traj).energy_J
                 for r in ("v15", "v15-mismatch")}
    path = file_of(traj, setpoint_file, "m.sp", energy_estimate_J=predicted["v15"])
    measured = {t: validate(path, t, engine="inprocess", record=tmp_path / f"{t}.mcap")
                .measured_energy_J for t in ("nominal", "mismatch")}
    ratio_model = predicted["v15-mismatch"] / predicted["v15"]
    ratio_measured = measured["mismatch"] / measured["nominal"]
    assert np.sign(ratio_measured - 1.0) == np.sign(ratio_model - 1.0)
    assert abs(ratio_measured - 1.0) > 0.1            # a large effect either way
    if dq[1] != 0.0:
        # joints sliding all the way: the two models agree on the size too
        assert ratio_measured == pytest.approx(ratio_model, rel=0.03)


def test_nominal_execution_reproduces_the_model_estimate(setpoint_file, tmp_path):
    """The in-process engine runs the planner's own closed loop: the plant's
    supply energy equals the model's, and the RTI-600 measurement is within
    its quantisation bound of the same formula on the plant's values."""
    from planner.problem import load_problem

    problem = load_problem("v15-pick-place")
    try:
        traj = rest_to_rest([0.5, -0.3, 0.2], 3.0)
        estimate = problem.evaluate(traj).result.energy_J
    finally:
        problem.close()
    path = file_of(traj, setpoint_file, "n.sp", energy_estimate_J=estimate)
    d = validate(path, engine="inprocess", record=tmp_path / "n.mcap").as_dict()
    assert d["model_energy_J"] == pytest.approx(estimate)
    assert d["plant_energy_J"] == pytest.approx(estimate, rel=1e-6)
    assert d["difference_pct"] == pytest.approx(100 * (d["measured_energy_J"] - estimate) / estimate)
    assert len(d["tracking_rms_rad"]) == 3 and max(d["tracking_max_rad"]) < 0.05
    assert not d["overcurrent"] and d["implausible_channels"] == []


def test_four_processes_validate_json(setpoint_file, tmp_path, capsys):
    """The default engine: the four processes in lockstep; the JSON keys of
    the issue; the recording is kept and readable."""
    from station.recording.mcap_reader import read_recording

    t, q = cosine_move([0.3, -0.1, 0.1], 1.0, 1.0)
    path = setpoint_file(t, q, "p.sp", energy_estimate_J=150.0, settle_s=0.5)
    record = tmp_path / "p.mcap"
    assert v15(["validate", str(path), "--json", "--record", str(record)]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("model_energy_J", "measured_energy_J", "difference_pct", "tracking_rms_rad",
                "tracking_max_rad", "peak_current_A", "overcurrent", "move_end",
                "final_error_rad", "settling_time_s", "admissible"):
        assert key in d
    assert d["engine"] == "processes" and d["mode"] == "lockstep"
    assert d["model_energy_J"] == 150.0 and d["settle_from"] == "header"
    assert d["samples"] == len(t) - 1 + 50          # one per period of the window
    assert d["window_ms"][1] - d["window_ms"][0] == (len(t) - 1 + 50) * 10
    assert d["move_end"]["ended"] and d["admissible"]
    # the one energy: the plant's supply energy, up to sampling and quantisation,
    # each of its parts measured: the quantisation within its bound
    assert abs(d["quantisation_J"]) <= d["quantisation_bound_J"]
    assert d["measured_energy_J"] == pytest.approx(
        d["plant_energy_J"] + d["sampling_J"] + d["quantisation_J"], abs=1e-6)
    assert abs(d["sampling_J"]) < 0.03 * d["plant_energy_J"]
    assert read_recording(record).complete


def test_truth_file(tmp_path):
    f = tmp_path / "heavy.toml"
    f.write_text('base = "v15"\n[links]\nmass = [52.3, 18.3, 45.0]\n[friction]\nuse_improved = true\n')
    t = load_truth(str(f))
    assert t.overrides == {"link_mass[3]": 45.0, "improved_friction": True}
    assert t.robot.links.mass[2] == 45.0


@pytest.mark.parametrize("text, message", [
    ("[links]\nmas = [1, 2, 3]\n", "[links].mas: unknown key"),
    ("[io]\nK_DAC = 1.0\n", "[io]: not a table of the plant"),
    ("[links]\nmass = [1, 2]\n", "links.mass: expected shape (3,)"),
    ("base = \"nobody\"\n", "unknown robot 'nobody'"),
    ("[links\n", "not valid TOML"),
    ("[simulation]\nstep_size = 5.0\n", "outside its range"),
])
def test_bad_truth_files_are_refused_naming_the_field(tmp_path, text, message):
    f = tmp_path / "t.toml"
    f.write_text(text)
    with pytest.raises(UserError, match=message.replace("[", r"\[").replace("(", r"\(")
                       .replace(")", r"\)")):
        load_truth(str(f))


def test_bad_inputs_give_clear_errors_and_nothing_runs(setpoint_file, tmp_path, capsys):
    missing = tmp_path / "none.sp"
    assert v15(["validate", str(missing)]) == 2
    assert "no such setpoint file" in capsys.readouterr().err
    junk = tmp_path / "junk.sp"
    junk.write_text("0 0.7853 -0.7853 -0.524\n")
    assert v15(["validate", str(junk)]) == 2
    assert "not a setpoint file" in capsys.readouterr().err
    t, q = cosine_move([0.1, 0.0, 0.0], 0.5)
    good = setpoint_file(t, q)
    text = good.read_text().splitlines()
    text[-3] = " ".join(text[-3].split()[:3])           # a missing column
    bad = tmp_path / "bad.sp"
    bad.write_text("\n".join(text) + "\n")
    assert v15(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"line {len(text) - 2}" in err and "missing column" in err
    assert v15(["validate", str(good), "--truth", "heavier"]) == 2
    assert "not nominal or mismatch" in capsys.readouterr().err
    # an existing recording is never overwritten
    record = tmp_path / "kept.mcap"
    record.write_bytes(b"precious")
    assert v15(["validate", str(good), "--record", str(record), "--engine", "inprocess"]) == 2
    assert "exists" in capsys.readouterr().err
    assert record.read_bytes() == b"precious"
    assert not list(tmp_path.glob("recordings"))
