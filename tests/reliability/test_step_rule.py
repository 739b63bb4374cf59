"""The one rule for a trajectory the robot can follow (controller.follow_limits),
wherever a trajectory enters: a long file period does not widen the step
bound, the writer never writes what the reader refuses, and CPU_2 holds the
last good setpoint and faults on a step it cannot follow whatever its
source."""

from __future__ import annotations

import numpy as np
import pytest

from controller import signals as S
from controller.fault_codes import Fault
from station.in_process import InProcessRunner
from controller.processes.cpu1.file_planner import load_setpoint_file
from controller.follow_limits import follow_limits
from controller.setpoint_file import SetpointFileError, read_setpoints, write_setpoints

Q0 = np.array([0.7853, -0.7853, -0.524])


def _hand_written(path, period_s, rows):
    """A setpoint file as a hand would write it (no writer checks)."""
    head = (f'# [setpoints]\n# format = "v15hil-setpoints"\n# version = 1\n# robot = "v15"\n'
            f'# period_s = {period_s}\n# joints = 3\n# lines = {len(rows)}\n'
            '# columns = ["t", "q1", "q2", "q3"]\n#\n')
    body = "".join(" ".join(f"{x:.9g}" for x in [k * period_s, *q]) + "\n"
                   for k, q in enumerate(rows))
    path.write_text(head + body)
    return path


def test_a_long_period_does_not_widen_the_step_bound(tmp_path):
    # the case of the report: period 1 s, joint 1 steps 2.9 rad between two lines
    path = _hand_written(tmp_path / "jump.sp", 1.0, [Q0, Q0, Q0 + [-2.9, 0, 0], Q0 + [-2.9, 0, 0]])
    with pytest.raises(SetpointFileError, match=r"jump.sp: line 12: joint 1 steps 2.9 rad.*"
                                                r"10 ms controller cycle"):
        read_setpoints(path)
    with pytest.raises(SetpointFileError, match="jump.sp: line 12"):
        load_setpoint_file(path)
    # the bound is the controller's: the same 0.0184 rad whatever the file's period
    lim = follow_limits("v15", 0.01)
    for period in (0.01, 0.1, 1.0):
        ok = [Q0 + [0.9 * lim.step_change[0] * min(k, 1), 0, 0] for k in range(3)]
        read_setpoints(_hand_written(tmp_path / "ok.sp", period, ok))
        bad = [Q0, Q0 + [1.1 * lim.step[0], 0, 0], Q0 + [1.1 * lim.step[0], 0, 0]]
        with pytest.raises(SetpointFileError, match="can follow"):
            read_setpoints(_hand_written(tmp_path / "bad.sp", period, bad))


def test_acceleration_bound(tmp_path):
    lim = follow_limits("v15", 0.01)
    # a step change within the speed bound but beyond the current limit's acceleration
    rows = [Q0, Q0, Q0 + [0.01, 0, 0], Q0 + [0.02, 0, 0]]
    assert 0.01 < lim.step[0] and 0.01 > lim.step_change[0]
    with pytest.raises(SetpointFileError, match="line 12: joint 1 changes its step"):
        read_setpoints(_hand_written(tmp_path / "acc.sp", 0.01, rows))
    with pytest.raises(SetpointFileError, match="not written: row 3: joint 1 changes its step"):
        write_setpoints(tmp_path / "w.sp", np.arange(4) * 0.01, np.array(rows),
                        header={"robot": "v15"})
    assert not (tmp_path / "w.sp").exists()


def test_the_writer_refuses_what_the_reader_refuses(tmp_path):
    t = np.arange(3) * 0.01
    for q, what in (([Q0, Q0 + [0.0, 0, 0], Q0 + [0.0, 80.0, 0]], "outside its range"),
                    ([Q0, Q0, Q0 + [np.nan, 0, 0]], "NaN or infinite")):
        with pytest.raises(SetpointFileError, match=what):
            write_setpoints(tmp_path / "x.sp", t, np.array(q), header={"robot": "v15"})
        assert not (tmp_path / "x.sp").exists()
    # three-link (linear amplifiers): the bound is the motors' no-load speed
    lim = follow_limits("three-link", 0.01)
    np.testing.assert_allclose(lim.speed, 24.0 / 0.4 * 0.01)
    with pytest.raises(SetpointFileError, match="not written: row 2"):
        write_setpoints(tmp_path / "tl.sp", [0.0, 0.01], np.array([[0, 0, 0], [0.8, 0, 0]]),
                        header={"robot": "three-link"})


@pytest.mark.parametrize("step", [2.9, 0.1])
def test_cpu2_holds_the_last_good_setpoint_and_faults(step):
    sp = S.step(Q0, [-step, 0.0, 0.0], 150, at=50)
    with InProcessRunner(q_start=Q0, homing="skip") as run:
        rec = run.run(sp)
        assert run.cycle.refused_steps == 1
        hist = [f for f in run.cycle.faults.history if f.fault is Fault.SETPOINT_STEP]
        assert len(hist) == 1 and "joint 1" in hist[0].detail
    assert rec.faults[-1] & Fault.SETPOINT_STEP
    # the held setpoint is the last good one, the servo is off, the arm did not slew
    assert np.allclose(rec.setpoint[50], Q0) and not rec.fresh[50]
    assert np.abs(rec.setpoint[:, 0] - Q0[0]).max() < 0.01
    assert rec.servo_on[49] and not rec.servo_on[-1]
    assert np.abs(rec.q_true[:, 0] - Q0[0]).max() < 0.01


def test_cpu2_follows_what_the_rule_allows():
    lim = follow_limits("v15", 0.01)
    v = 0.8 * lim.speed[0]
    ramp = S.ramp(Q0, [v * 0.2, 0, 0], 200, at=20)    # a gentle ramp: no fault
    with InProcessRunner(q_start=Q0, homing="skip") as run:
        rec = run.run(ramp)
        assert run.cycle.refused_steps == 0
    assert rec.faults[-1] == 0
