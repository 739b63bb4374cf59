"""Planner switch through hold, and the hand controller planner, in a
lockstep run: the operator (user task) switches from the sinewave to the
hand controller; the switch task holds the last setpoint while CPU_0's hand
controller device opens, then the hand planner moves the tool point at the
commanded Cartesian speed through the inverse kinematics."""

from __future__ import annotations

import numpy as np
import pytest

from robot_model.pinocchio_model import PinocchioArm

from .conftest import read, wait_until

GAIN = 0.1      # m/s at full deflection (the planner's default)


def test_switch_sinewave_to_hand_controller_through_hold(config, start_run):
    cfg = config(mode="lockstep", duration_s=4.0, planner="sinewave",
                 planner_params={"amplitude": [0.05, 0.0, 0.0], "frequency": 0.5})
    run = start_run(cfg)
    lay = run.layout
    # the hand controller pushed down (z axis, -3 V of 10: away from the
    # stretched-elbow singularity above the start posture)
    r = run.ask(lay.world, {"command": "hand_controller", "volts": [0, 0, -3.0, 0, 0, 0]})
    assert r["ok"]
    wait_until(lambda: run.t_ms >= 300, 60, "t >= 300 ms")
    r = run.ask(lay.user, {"command": "planner", "name": "hand"})
    assert r == {"ok": True, "switching_to": "hand"}
    bad = run.ask(lay.user, {"command": "planner", "name": "spline"})
    assert not bad["ok"] and "unknown planner" in bad["error"]
    assert run.ask(lay.user, {"command": "dance"})["error"] == "invalid request"
    run.wait()
    run.stop()
    rec = read(run.record_path)
    sent = rec.of("cpu1/setpoint")
    names = [s["planner"] for s in sent]
    first_hold = names.index("hold")
    first_hand = names.index("hand")
    assert set(names[:first_hold]) == {"sinewave"}
    assert first_hand > first_hold and set(names[first_hold:first_hand]) == {"hold"}
    # hold keeps the last sinewave setpoint
    last_sine = np.array(sent[first_hold - 1]["q"])
    for s in sent[first_hold:first_hand]:
        np.testing.assert_array_equal(s["q"], last_sine)
    # CPU_0's hand controller loop was opened for it, and reads the 5 V
    hand = rec.of("cpu0/hand/data")
    assert hand and all(h["axes"][2] == pytest.approx(-0.3, abs=0.001) for h in hand)
    # the tool point sinks at 0.3 * GAIN, x and y stay (pinocchio, independently)
    arm = PinocchioArm("v15")
    moving = [s for s in sent[first_hand:] if np.any(s["deflection"])]
    assert len(moving) > 200
    tips = np.array([arm.tip_position(s["q"]) for s in moving])
    t = np.array([s["t_ms"] for s in moving]) / 1000.0
    slope = np.polyfit(t, tips[:, 2], 1)[0]
    assert slope == pytest.approx(-0.3 * GAIN, rel=0.01)
    assert np.abs(tips[:, :2] - tips[0, :2]).max() < 1e-3
    # and the arm follows: the plant's own tool point (FMU output), a few
    # controller periods behind
    *plant, final = rec.of("hardware/plant")       # the last: the hardware's safe stop
    end = plant[-1]
    assert end["t_ms"] == 4000 and final["t_ms"] == 4005 and not final["servo_powered"]
    arm_z = arm.tip_position(end["q"])[2]
    assert arm_z == pytest.approx(tips[-1, 2], abs=0.01)


def test_live_parameters_period_and_upload(config, start_run):
    from runtime.zenoh_layout import request_all

    cfg = config(mode="lockstep", duration_s=2.0, planner="sinewave",
                 planner_params={"amplitude": [0.02, 0.0, 0.0], "frequency": 1.0})
    run = start_run(cfg)
    lay = run.layout
    wait_until(lambda: run.t_ms >= 200, 60, "t >= 200 ms")
    r = run.ask(lay.user, {"command": "set", "params": {"amplitude": [0.02, 0.01, 0.0]}})
    assert r["ok"] and r["params"]["amplitude"] == [0.02, 0.01, 0.0]
    bad = run.ask(lay.user, {"command": "set", "params": {"frequency": 100.0}})
    assert not bad["ok"] and "peak speed" in bad["error"]
    assert run.ask(lay.user, {"command": "period", "period_ms": 20}) == {"ok": True,
                                                                         "period_ms": 20}
    assert not run.ask(lay.user, {"command": "period", "period_ms": 0})["ok"]
    run.wait()
    status = run.ask(lay.user, {"command": "status"})
    upload = request_all(run.session, lay.upload, {"what": "setpoints"}, timeout_s=5)
    state_up = request_all(run.session, lay.upload, {"what": "state", "since_ms": 1000, "n": 10},
                           timeout_s=5)
    bad_up = run.ask(lay.upload, {"what": "video"})
    run.stop()
    rec = read(run.record_path)
    sent = rec.of("cpu1/setpoint")
    # joint 2 joined the wave when it was set, joint 1 kept its wave
    q2 = np.array([s["q"][1] for s in sent])
    assert np.ptp(q2[:10]) == 0.0 and np.ptp(q2) > 0.015
    assert status["params"]["amplitude"] == [0.02, 0.01, 0.0] and status["period_ms"] == 20
    # the planner period went from 10 to 20 ms; the controller then sees a
    # new setpoint every other cycle
    gaps = np.diff([s["t_ms"] for s in sent])
    assert set(gaps[:15]) == {10} and set(gaps[-20:]) == {20}
    state = rec.of("cpu2/state")
    assert state[-1]["stale"] >= 40
    # the upload area holds what was sent and returned, time stamped
    records = [r for part in upload for r in part["records"]]
    assert sum(p["parts"] == len(upload) for p in upload) == len(upload)
    assert [r["seq"] for r in records] == [s["seq"] for s in sent]
    assert [r["q"] for r in records] == [s["q"] for s in sent]
    got = state_up[0]["records"]
    assert len(got) == 10 and got[-1]["t_ms"] == state[-1]["t_ms"]
    assert all(g["t_ms"] >= 1000 for g in got)
    assert not bad_up["ok"] and "what" in bad_up["error"]
