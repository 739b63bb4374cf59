"""The path planners of CPU_1 on their own: the sinewave against its
formula, live changes and their refusals, the file planner's checks, hold,
the hand controller's inverse kinematics near a singular posture, and the
switch task's hold stage."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.follow_limits import follow_limits
from controller.processes.cpu1.file_planner import FilePlanner
from controller.processes.cpu1.hand_controller import HandControllerPlanner
from controller.processes.cpu1.hold import HoldPlanner
from controller.processes.cpu1.path_planner import PlannerLimits
from controller.processes.cpu1.sinewave import SinewavePlanner
from controller.processes.cpu1.switch_planner import SwitchPathPlanner
from controller.setpoint_file import write_setpoints
from controller.signals import sinewave
from robot_model.pinocchio_model import PinocchioArm
from v15base.errors import UserError

from .conftest import Q_START, ROBOT

LIM = PlannerLimits("v15", 10)


def test_limits_come_from_the_loop_speed_limit():
    # the law's clip, 1000 counts = 4.9 V, over K_tach: 204.2 rad/s at the motor,
    # 1/100 through the gear, 90 % of it (the rule's reserve)
    assert LIM.step[0] == pytest.approx(0.9 * 1000 * 0.0049 / 0.024 / 100 * 0.01, rel=1e-6)
    assert LIM.speed[0] == pytest.approx(1.8375, rel=1e-4)
    # the joint range less the loop's margin, as CPU_2 checks it
    lim = follow_limits("v15")
    np.testing.assert_array_equal(LIM.joint_max, lim.joint_max)
    assert LIM.joint_max[1] < ROBOT.joint_max[1]


def test_sinewave_follows_its_formula_and_changes_live():
    # a phase of 90 degrees starts 0.1 rad from the held posture: refused
    p = SinewavePlanner(LIM, {"amplitude": [0.2, 0.1, 0.0], "frequency": [0.5, 1.0, 0.0],
                              "phase": [0.0, math.pi / 2, 0.0]})
    with pytest.raises(UserError, match="sinewave start: joint 2 would step 0.1 rad"):
        p.start(1000, Q_START)
    p = SinewavePlanner(LIM, {"amplitude": [0.2, 0.1, 0.0], "frequency": [0.5, 1.0, 0.0],
                              "phase": [0.0, math.pi, 0.0]})
    p.start(1000, Q_START)
    for t in (1000, 1250, 1730):
        tau = (t - 1000) / 1000
        sp = p.setpoint(t)
        expect = Q_START + np.array([0.2 * math.sin(math.pi * tau),
                                     0.1 * math.sin(2 * math.pi * tau + math.pi), 0.0])
        np.testing.assert_allclose(sp.q, expect, atol=1e-12)
        assert sp.qd[0] == pytest.approx(0.2 * math.pi * math.cos(math.pi * tau))
    with pytest.raises(UserError, match="below its limit"):
        p.set({"centre": [0.0, -2.25, 0.0]})          # joint 2 would leave its range
    with pytest.raises(UserError, match="peak speed"):
        p.set({"frequency": 5.0})                       # 0.2 * 2 pi * 5 = 6.3 rad/s
    # a 0.1 rad jump of the centre: taken, the setpoints slew to the new wave at the
    # loop's speed limit, one step of the rule per period, until they are on it
    last = p.setpoint(1730).q
    p.set({"centre": list(Q_START + [0.1, 0, 0])})
    q = np.array([p.setpoint(1730 + 10 * k).q for k in range(1, 11)])
    steps = np.abs(np.diff(np.vstack([last, q]), axis=0))
    assert (steps <= LIM.step + 1e-12).all() and steps[0, 0] == pytest.approx(LIM.step[0])
    tau = (1830 - 1000) / 1000
    assert q[-1][0] == pytest.approx(Q_START[0] + 0.1 + 0.2 * math.sin(math.pi * tau))
    assert p.setpoint(1840).qd is not None                 # on the wave again
    p.set({"amplitude": [0.2, 0.1, 0.01]})            # joint 3 starts at phase 0: no jump
    assert p.parameters()["amplitude"] == [0.2, 0.1, 0.01]
    with pytest.raises(UserError, match="unknown parameter"):
        p.set({"offset": 1})


def test_one_sinewave_for_the_planner_and_the_setpoint_arrays():
    """CPU_1's sinewave planner and controller.signals.sinewave (v15 control run
    --sinewave, the tests' setpoints) are one formula: the same bits per cycle."""
    params = {"centre": list(Q_START), "amplitude": [0.2, 0.1, 0.05],
              "frequency": [0.5, 0.25, 1.0], "phase": [0.0, math.pi, 0.0]}
    p = SinewavePlanner(LIM, params)
    p.start(0, Q_START + np.array([0.0, 0.1 * math.sin(math.pi), 0.0]))
    rows = sinewave(params["centre"], params["amplitude"], params["frequency"],
                    params["phase"], n=300, period_ms=10)
    planned = np.array([p.setpoint(10 * k).q for k in range(300)])
    assert np.array_equal(planned, rows)


def test_hold_moves_only_by_steps_the_joints_can_follow():
    h = HoldPlanner(LIM, Q_START)
    h.set({"q": list(Q_START + [0.01, 0, 0])})
    np.testing.assert_allclose(h.setpoint(0).q, Q_START + [0.01, 0, 0])
    with pytest.raises(UserError, match="would step"):
        h.set({"q": list(Q_START + [0.5, 0, 0])})


def test_file_planner_checks(tmp_path):
    t = np.arange(20) * 0.02
    q = np.tile(Q_START, (20, 1))
    write_setpoints(tmp_path / "p20.txt", t, q, header={"robot": "v15", "period_s": 0.02})
    with pytest.raises(UserError, match="period 20 ms differs"):
        FilePlanner(LIM, tmp_path / "p20.txt")
    write_setpoints(tmp_path / "f.txt", t / 2, q + [0.3, 0, 0], header={"robot": "v15",
                                                                       "period_s": 0.01})
    f = FilePlanner(LIM, tmp_path / "f.txt")
    with pytest.raises(UserError, match="first line from the held posture"):
        f.start(0, Q_START)                           # 0.3 rad away from where the arm is
    f.start(0, Q_START + [0.29, 0, 0])
    rows = [f.setpoint(10 * k).info["row"] for k in range(22)]
    assert rows == list(range(1, 21)) + [20, 20] and f.finished


def test_hand_planner_stays_bounded_at_a_singular_posture():
    arm = PinocchioArm("v15")
    q = np.array([0.3, -0.5, 0.0])                    # elbow stretched: singular
    x = arm.tip_position(q) + [0.0, 0.0, 0.05]        # beyond reach along the arm
    p = HandControllerPlanner(LIM, lambda: [0.0, 0.0, 1.0, 0, 0, 0], arm=arm)
    dq = p.ik.solve(x, q) - q
    assert np.all(np.isfinite(dq)) and np.abs(dq).max() < 1.0
    p.start(0, q)
    prev = q
    for k in range(1, 50):                            # pushing outwards: no jump, no wind-up
        sp = p.setpoint(10 * k)
        assert np.all(np.abs(sp.q - prev) <= LIM.step + 1e-12)
        prev = sp.q
    assert np.linalg.norm(p.x - arm.tip_position(sp.q)) < 1e-3


class _Devices:
    def __init__(self, fail=None):
        self.log, self.fail = [], fail

    def open(self, d):
        if d == self.fail:
            raise RuntimeError(f"{d} did not open")
        self.log.append(("open", d))

    def close(self, d):
        self.log.append(("close", d))


def test_switch_goes_through_hold_and_opens_the_new_devices():
    events = []
    hold = HoldPlanner(LIM, Q_START)
    sine = SinewavePlanner(LIM, {"amplitude": 0.05, "frequency": 1.0})
    sw = SwitchPathPlanner(hold, sine, _Devices(), lambda *a, **k: events.append(a), True)
    names = [sw.step(10 * k).info["planner"] for k in range(5)]
    assert names == ["sinewave"] * 5
    last = sw.last_q.copy()
    hand = HandControllerPlanner(LIM, lambda: None)
    sw.request(hand)
    with pytest.raises(UserError, match="in progress"):
        sw.request(HoldPlanner(LIM, Q_START))
    sp = sw.step(50)
    assert sp.info["planner"] == "hold"
    np.testing.assert_array_equal(sp.q, last)
    assert sw.devices.log == [("open", "hand")]
    assert sw.step(60).info["planner"] == "hand" and sw.active is hand
    # a device that does not open: the switch fails and hold stays
    sw2 = SwitchPathPlanner(hold, sine, _Devices(fail="hand"), lambda *a, **k: events.append(a),
                            True)
    sw2.step(0)
    sw2.request(HandControllerPlanner(LIM, lambda: None))
    sw2.step(10)
    assert sw2.step(20).info["planner"] == "hold"
    assert any("did not open" in e[1] for e in events)
