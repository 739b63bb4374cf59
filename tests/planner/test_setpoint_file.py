"""Setpoint files: round trip, atomic writing, and refusal of bad files
naming the line."""

import math
import os

import numpy as np
import pytest

from robot_model.parameters import load_robot
from controller.calibration import calibration
from controller.setpoint_file import (SetpointFileError, joint_step_limits, read_setpoints,
                                   write_setpoints)
from v15base.errors import UserError

Q0 = np.array([0.7853, -0.7853, -0.524])


def good(tmp_path, n=5, qd=True, **header):
    t = np.arange(n) * 0.01
    q = Q0 + np.outer(np.arange(n), [0.001, -0.002, 0.0005])
    path = tmp_path / "sp.txt"
    h = {"robot": "v15", "period_s": 0.01, "energy_estimate_J": 1234.5, **header}
    write_setpoints(path, t, q, (np.gradient(q, t, axis=0) if qd else None), h)
    return path, t, q


def test_round_trip_with_header(tmp_path):
    path, t, q = good(tmp_path, problem={"name": "v15-pick-place", "time_initial_s": 20.0},
                      method="powell")
    sp = read_setpoints(path)
    np.testing.assert_allclose(sp.t, t)
    np.testing.assert_allclose(sp.q, q, atol=1e-9)
    assert sp.qd.shape == q.shape
    assert sp.period == 0.01 and sp.robot == "v15"
    assert sp.header["energy_estimate_J"] == 1234.5 and sp.header["method"] == "powell"
    assert sp.header["problem"]["name"] == "v15-pick-place"


def test_without_velocities(tmp_path):
    path, _, _ = good(tmp_path, qd=False)
    assert read_setpoints(path).qd is None


def test_written_atomically(tmp_path):
    path, _, _ = good(tmp_path)
    good(tmp_path, n=7)                          # overwrite in place
    assert read_setpoints(path).t.size == 7
    assert os.listdir(tmp_path) == ["sp.txt"]    # no temporary left behind


def replace_line(path, number, new):
    lines = path.read_text().splitlines()
    lines[number - 1] = new
    path.write_text("\n".join(lines) + "\n")


def data_line(path, k):
    """1-based line number of data row k."""
    lines = path.read_text().splitlines()
    first = next(i for i, s in enumerate(lines) if not s.startswith("#"))
    return first + 1 + k


@pytest.mark.parametrize("row,text,message", [
    (2, "0.02 0.7873 -0.7893 -0.523", "4 columns, expected 7"),
    (2, "0.01 0.7873 -0.7893 -0.523 0 0 0", "does not increase"),
    (2, "0.02 nan -0.7893 -0.523 0 0 0", "NaN"),
    (2, "0.02 0.78x -0.7893 -0.523 0 0 0", "not a number"),
    (2, "0.025 0.7873 -0.7893 -0.523 0 0 0", "is not the period"),
    (2, "0.02 0.9 -0.7893 -0.523 0 0 0", "joint 1 steps"),
])
def test_bad_lines_are_refused_naming_the_line(tmp_path, row, text, message):
    path, _, _ = good(tmp_path)
    n = data_line(path, row)
    replace_line(path, n, text)
    with pytest.raises(SetpointFileError) as exc:
        read_setpoints(path)
    assert f"line {n}:" in str(exc.value) and message in str(exc.value)
    assert isinstance(exc.value, UserError)


def test_wrong_joint_count_is_refused(tmp_path):
    path = tmp_path / "sp.txt"
    t = np.arange(3) * 0.01
    write_setpoints(path, t, np.zeros((3, 2)), header={"robot": "v15"})
    with pytest.raises(SetpointFileError, match="joints = 2, but robot 'v15' has 3"):
        read_setpoints(path)


def test_truncated_file_is_refused(tmp_path):
    path, _, _ = good(tmp_path)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(SetpointFileError, match="truncated"):
        read_setpoints(path)


def test_not_a_setpoint_file(tmp_path):
    path = tmp_path / "x.txt"
    path.write_text("0 0 0 0\n")
    with pytest.raises(SetpointFileError, match="line 1: not a setpoint file"):
        read_setpoints(path)
    with pytest.raises(SetpointFileError, match="cannot read"):
        read_setpoints(tmp_path / "missing.txt")


def test_step_bound_comes_from_the_loop_speed_limit(tmp_path):
    # the PI law's output clip (1000 counts, 4.9 V) commands at most 204 rad/s
    # motor speed through the velocity servo, half its ~4000 rpm full scale;
    # the rule keeps a 10 % reserve
    robot = load_robot("v15")
    omega_full = robot.amplifier.v_in_max / robot.amplifier.K_tach
    assert omega_full * 60 / (2 * math.pi) == pytest.approx(4000, rel=0.01)
    omega_max = 1000 * calibration("v15").K_DAC / robot.amplifier.K_tach
    limit = joint_step_limits("v15", 0.01)
    np.testing.assert_allclose(limit, 0.9 * 0.01 * omega_max * np.array([0.01, 0.01, 0.0101]))
    for step, ok in ((0.999 * limit[0], True), (1.001 * limit[0], False)):
        path = tmp_path / "s.txt"
        q = np.array([Q0, Q0 + [step, 0, 0]])
        if ok:
            write_setpoints(path, [0.0, 0.01], q, header={"robot": "v15"})
            read_setpoints(path)
        else:
            # the writer refuses it, and so does the reader of a file made by hand
            with pytest.raises(SetpointFileError, match="not written: row 2: .*can follow"):
                write_setpoints(path, [0.0, 0.01], q, header={"robot": "v15"})
            write_setpoints(path, [0.0, 0.01], np.array([Q0, Q0]), header={"robot": "v15"})
            text = path.read_text().splitlines()
            text[-1] = " ".join(f"{x:.9g}" for x in [0.01, *q[1]])
            path.write_text("\n".join(text) + "\n")
            with pytest.raises(SetpointFileError, match="line .*more than the loop can follow"):
                read_setpoints(path)


def test_robot_mismatch(tmp_path):
    path, _, _ = good(tmp_path)
    with pytest.raises(SetpointFileError, match="not 'three-link'"):
        read_setpoints(path, robot="three-link")
