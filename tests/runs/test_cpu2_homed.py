"""CPU_2's per-joint ``homed`` flags in the four-process run (lockstep):
with ``homing="run"`` they go from false to true one joint at a time, in the
homing order, each in the cycle that zeroes the joint's software encoder at
its home reference pulse, after the creep the procedure implies (edge to
pulse at the creep speed); the controller runs only once all three are set.
With ``homing="skip"`` the arm is homed at its start posture from the first
state on."""

from __future__ import annotations

import math

import numpy as np

from controller.homing import HomingSpeeds
from io_emulator.io_parameters import load_io
from robot_model.parameters import load_robot

from .conftest import Q_START, read

IO = load_io("v15")     # the hardware's figures: the physics the expectations follow
ROBOT = load_robot("v15")
T_DIAG = np.abs(np.diag(ROBOT.drives.motor_to_joint))
# each joint's home edge: home_edge_offset_rev motor revolutions on the joint's positive side
EDGE = np.asarray(IO.home_q) + np.asarray(IO.home_edge_offset_rev) * 2 * math.pi * T_DIAG
COUNT = 2 * math.pi / IO.encoder_counts_per_rev * T_DIAG        # rad of joint per count


def _homing_messages(rec) -> list[tuple[int, str]]:
    return [(e["t_ms"], e["text"]) for e in rec.of("cpu2/events")
            if e["kind"] == "message" and e.get("channel") == "homing"]


def test_homed_flags_rise_joint_by_joint_as_homing_runs(config, start_run):
    # joints 1 and 3 start on the positive side of their home edge, joint 2 on the negative
    q0 = tuple(EDGE + np.array([0.03, -0.02, 0.03]))
    cfg = config(mode="lockstep", duration_s=8.5, homing="run", q_start=q0)
    run = start_run(cfg)
    run.wait()
    status = run.ask(run.layout.control("cpu2"), {"command": "status"})
    summary = run.stop()
    assert summary["faults"] == []
    assert status["homed"] == [True, True, True] and status["controller_mode"] == "running"

    rec = read(run.record_path)
    states = rec.of("cpu2/state")
    homed = np.array([s["homed"] for s in states])
    assert homed.shape == (850, 3) and not homed[0].any()
    # a flag once set stays set (no encoder jump here)
    assert (np.diff(homed.astype(int), axis=0) >= 0).all()
    rise = [int(np.argmax(homed[:, j])) for j in range(3)]
    assert all(homed[-1]) and rise[0] < rise[1] < rise[2]       # the order 1, 2, 3

    messages = _homing_messages(rec)
    done = {int(text[6]) - 1: t for t, text in messages if text.endswith(": homed")}
    creep = {int(text[6]) - 1: t for t, text in messages
             if text.endswith("creeping to the reference pulse")}
    starts = {int(text[6]) - 1: t for t, text in messages if "seeking in" in text}
    speeds = HomingSpeeds()
    for j in range(3):
        t_homed = states[rise[j]]["t_ms"]
        # the flag rises in the very cycle the joint's encoder is zeroed
        assert t_homed == done[j], (j, t_homed, done)
        # every state before it: not homed, and the controller not yet running
        assert all(s["mode"] in ("enabling", "homing") for s in states[:rise[j] + 1])
        # the creep runs from the home edge to the reference pulse at the creep speed
        expected_s = (EDGE[j] - IO.home_q[j]) / speeds.creep
        assert abs((t_homed - creep[j]) / 1000.0 - expected_s) <= 0.1, (j, t_homed, creep[j])
        # the angle then reads the joint's home, to a few counts
        assert abs(states[rise[j]]["q"][j] - IO.home_q[j]) <= 5 * COUNT[j]
    # the next joint starts homing in the cycle after the last one was homed
    assert starts[1] == done[0] + 10 and starts[2] == done[1] + 10
    # the controller runs from the cycle after the last flag rose, with all three set
    first_running = next(i for i, s in enumerate(states) if s["mode"] == "running")
    assert first_running == rise[2] + 1
    assert all(s["homed"] == [True, True, True] for s in states[first_running:])


def test_homed_from_the_first_state_when_homing_is_skipped(config, start_run):
    run = start_run(config(mode="lockstep", duration_s=0.3, homing="skip", q_start=tuple(Q_START)))
    run.wait()
    run.stop()
    states = read(run.record_path).of("cpu2/state")
    assert len(states) == 30
    assert all(s["homed"] == [True, True, True] for s in states)
