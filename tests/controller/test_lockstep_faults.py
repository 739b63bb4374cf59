"""Fatal errors on the emulated hardware: servo power off within one cycle,
brakes on, the fault latched and reported, re-enable only by acknowledge."""

import numpy as np
import pytest

from controller.fault_codes import Fault
from controller.master import Mode
from .conftest import Q_START

ONSET_MS = 505          # between the cycles at 500 and 510 ms
SEEN = 51               # index of the cycle at 510 ms

CASES = {
    "emergency_stop": (Fault.EMERGENCY_STOP,
                       {"kind": "binary_input", "name": "emergency_stop", "duration_ms": 200}),
    "power_fail": (Fault.POWER_FAIL,
                   {"kind": "binary_input", "name": "power_fail", "duration_ms": 200}),
    "interface_failure": (Fault.INTERFACE_FAILURE, {"kind": "interface_failure", "duration_ms": 200}),
    # beyond what the motor can turn in 10 ms (4281 counts)
    "encoder_jump": (Fault.ENCODER_JUMP,
                     {"kind": "encoder_glitch", "joint": 2, "counts": 6000, "duration_ms": 200}),
}


def press_acknowledge(at):
    def on_cycle(run, k):
        if k in at:
            run.emulator.set_input("error_acknowledge", True)
        elif k - 1 in at:
            run.emulator.set_input("error_acknowledge", False)
    return on_cycle


@pytest.mark.parametrize("case", list(CASES))
def test_fatal_error_cuts_servo_power_within_one_cycle(runner, case):
    fault, snippet = CASES[case]
    run = runner(faults=[{**snippet, "start_ms": ONSET_MS}])
    seen = {}

    def on_cycle(r, k):
        seen[k] = (r.emulator.servo_powered, r.emulator.plant.outputs())

    rec = run.run(None, 0.6, on_cycle=on_cycle)
    assert rec.servo_on[SEEN - 1] and not rec.servo_on[SEEN]
    assert rec.faults[SEEN - 1] == 0 and rec.faults[SEEN] & fault
    powered, plant = seen[SEEN + 1]               # one period after the onset cycle
    assert not powered
    assert plant.brake_engaged
    np.testing.assert_allclose(plant.current, 0.0, atol=1e-9)
    assert rec.servo_counts[SEEN:].max() == 0 and rec.servo_counts[SEEN:].min() == 0
    assert run.emulator.outputs()["brake"] and run.emulator.outputs()["error_lamp"]
    assert not run.emulator.outputs()["enable_controller"]
    assert rec.fault_history[0].fault is fault and rec.fault_history[0].t_ms == 510
    assert any("fatal error" in m.text for m in rec.messages if m.channel == "dialogue")
    # latched: still off after the cause has gone (t > 705 ms), no acknowledge
    assert not rec.servo_on[-1] and rec.mode[-1] == Mode.FAULT.code


def test_watchdog_expiry_when_the_controller_stalls(runner):
    run = runner()
    run.run(None, 0.2)
    run.stall(25)                       # 0xff allows 20 ms
    assert not run.emulator.servo_powered
    assert run.emulator.plant.outputs().brake_engaged
    rec = run.run(None, 0.2)
    assert rec.faults[0] & Fault.WATCHDOG
    assert not rec.servo_on.any()
    assert not run.emulator.servo_powered


def test_acknowledge_only_when_cause_cleared_and_reenable_holds_posture(runner):
    run = runner(faults=[{"kind": "binary_input", "name": "emergency_stop",
                          "start_ms": ONSET_MS, "duration_ms": 300}])
    # acknowledge at 700 ms (e-stop still held: refused) and at 1000 ms
    rec = run.run(None, 1.6, on_cycle=press_acknowledge({70, 100}))
    assert not rec.servo_on[51:100].any()             # refused while the cause is present
    k = 100                                           # the cycle that saw the second press
    assert rec.servo_on[k] and rec.faults[k] == 0
    assert rec.mode[-1] == Mode.RUNNING.code
    # joints 2 and 3 were braked, joint 1 coasted to rest: the arm is held
    # where it stands at the re-enable, not driven back to the old setpoint
    np.testing.assert_allclose(rec.setpoint[k:], np.tile(rec.q_measured[k], (len(rec.t) - k, 1)))
    assert np.abs(rec.q_true[k:] - rec.q_measured[k]).max() < 0.003


def test_encoder_jump_asks_for_homing_again(runner):
    run = runner(faults=[{"kind": "encoder_glitch", "joint": 2, "counts": 6000,
                          "start_ms": ONSET_MS, "duration_ms": 50}])
    rec = run.run(None, 1.1, on_cycle=press_acknowledge({100}))
    assert rec.mode[-1] == Mode.HOMING.code        # joint 2's count (and joint 3's angle) lost
    assert run.cycle.angles.homed == [True, False, False]


def test_lost_register_access_is_fatal(runner):
    """Over CAN a lost request frame is a transaction timeout, i.e. a refused
    access: fatal like the others. Every frame of the cycle at 510 ms is lost
    (its relay write too), so the relays open with the next cycle's write."""
    run = runner(transport="virtual-can",
                 faults=[{"kind": "can_drop", "every": 1, "start_ms": 510, "duration_ms": 1}])
    powered = {}
    rec = run.run(None, 0.6, on_cycle=lambda r, k: powered.setdefault(k, r.emulator.servo_powered))
    assert rec.servo_on[SEEN - 1] and not rec.servo_on[SEEN]
    assert rec.faults[SEEN] & Fault.BUS_ERROR
    assert "timeout" in rec.fault_history[0].detail
    assert not powered[SEEN + 2] and not run.emulator.servo_powered


def test_stale_setpoints_are_counted_and_reused(runner):
    sp = np.tile(Q_START, (100, 1))
    sp[:, 0] += np.linspace(0.0, 0.05, 100)
    missing = [10, 11, 12, 40, 77]
    sp[missing] = np.nan
    rec = runner().run(sp)
    assert rec.stale_count[-1] == len(missing)
    assert not rec.fresh[missing].any() and rec.fresh.sum() == 100 - len(missing)
    for k in missing:
        prev = max(i for i in range(k) if i not in missing)
        np.testing.assert_array_equal(rec.setpoint[k], sp[prev])


def test_binary_outputs_follow_the_controller(runner):
    run = runner()
    run.run(None, 0.05)
    out = run.emulator.outputs()
    assert out["enable_controller"] and not out["brake"] and not out["error_lamp"]
    assert not out["gripper"]
    run.cycle.set_gripper(True)
    run.run(None, 0.01)
    assert run.emulator.outputs()["gripper"]
