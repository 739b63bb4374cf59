"""Homing on the emulated cards (io.md procedure): from either side of each
joint's home edge the software encoder ends zeroed at the hardware's home
reference pulse, whose joint angles are robots.toml's io.home_q."""

import numpy as np
import pytest

from controller.fault_codes import Fault
from controller.homing import HomingSpeeds
from controller.master import Mode
from .conftest import COUNT, IO, ROBOT

EDGE = np.asarray(IO.home_q) + np.asarray(IO.home_edge_offset_rev) * 2 * np.pi * np.abs(
    np.diag(ROBOT.drives.motor_to_joint))


@pytest.mark.parametrize("side", [+1, -1])
def test_homing_from_either_side_of_the_edges(runner, side):
    q_start = EDGE + side * np.array([0.12, 0.10, 0.15])
    run = runner(q_start=q_start, homing="run")
    rec = run.home(max_s=40.0)
    assert run.cycle.angles.all_homed
    # measured = true joint angles: the zero is at the true reference pulse
    assert np.abs(rec.q_measured[-1] - rec.q_true[-1]).max() <= 5 * COUNT
    homing = [m.text for m in rec.messages if m.channel == "homing"]
    word = "positive side" if side > 0 else "negative side"
    assert sum(word in t for t in homing) == 3
    assert [t for t in homing if t.endswith(": homed")] == [f"joint {j}: homed" for j in (1, 2, 3)]
    assert homing[-1] == "all joints homed"
    # the arm is then held and follows setpoints in the homed coordinates: a
    # ramp from the held posture (its first step is judged from there)
    target = np.asarray(IO.home_q) + np.array([0.05, -0.05, 0.05])
    ramp = rec.q_measured[-1] + np.linspace(0, 1, 21)[1:, None] * (target - rec.q_measured[-1])
    after = run.run(np.vstack([ramp, np.tile(target, (180, 1))]))
    assert not after.faults.any()
    assert np.abs(after.q_true[-1] - target).max() < 0.02 * 0.05     # settled to 2 %


def test_homing_that_finds_no_edge_is_a_fault(runner):
    run = runner(q_start=EDGE + 0.5, homing="run", homing_speeds=HomingSpeeds(max_travel=0.05))
    rec = run.run(None, 2.0)
    assert rec.faults[-1] & Fault.HOMING_FAILED
    assert rec.mode[-1] == Mode.FAULT.code and not run.emulator.servo_powered
    assert any("homing failed" in m.text for m in rec.messages)
