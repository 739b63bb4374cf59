"""Master sequence: start-up order, dialogue messages, recovery paths (fed
with hand-made inputs; the homing itself is tested in test_homing and on the
emulator in test_lockstep_homing)."""

import numpy as np

from controller.master import MasterInput, MasterSequence, Mode, OperatorMessages
from controller.status_bits import IoBits

NAMES = ("emergency_stop", "air_off", "servo_off", "program_stop", "program_auto",
         "program_start", "error_acknowledge", "power_fail", "cycle_enable")


def bits(**on):
    return IoBits((0, 0), {n: bool(on.get(n, False)) for n in NAMES})


def feed(m, b=None, fault=False, homed=(True, True, True), q=(0.0, 0.0, 0.0), t=0):
    return m.step(MasterInput(t, b or bits(), list(q), list(q), None, fault,
                              "emergency stop" if fault else "", list(homed)))


def test_start_up_order_and_messages():
    msgs = OperatorMessages()
    m = MasterSequence(msgs, None, 0.01, enable_settle_cycles=2)
    outs = [feed(m, t=10 * k) for k in range(4)]
    assert [o.mode for o in outs] == [Mode.ENABLING, Mode.ENABLING, Mode.RUNNING, Mode.RUNNING]
    assert all(o.servo_on for o in outs)
    assert outs[0].start_hold and outs[0].setpoint is not None   # holds while the relays settle
    assert outs[3].setpoint is None                               # then follows the buffer
    assert msgs.of("dialogue")[:2] == ["switching servo power on", "controller running"]
    assert msgs.of("status")[0] == "hardware initialised"


def test_unhomed_goes_to_homing_and_asks_for_home_status():
    m = MasterSequence(OperatorMessages(), None, 0.01, enable_settle_cycles=0)
    o = feed(m, homed=(False, False, False))
    assert o.mode is Mode.HOMING and o.want_home_status and o.servo_on


def test_wait_for_program_start_edge():
    m = MasterSequence(OperatorMessages(), None, 0.01, wait_for_start=True, enable_settle_cycles=0)
    assert feed(m, bits(program_start=True)).mode is Mode.WAIT_START   # held at start: no edge
    assert feed(m).mode is Mode.WAIT_START
    assert not feed(m).servo_on
    assert feed(m, bits(program_start=True)).mode is Mode.RUNNING


def test_fault_switches_off_until_cleared():
    msgs = OperatorMessages()
    m = MasterSequence(msgs, None, 0.01, enable_settle_cycles=0)
    feed(m)
    o = feed(m, fault=True)
    assert o.mode is Mode.FAULT and not o.servo_on
    assert "press error acknowledge" in msgs.of("dialogue")[-1]
    assert feed(m, fault=True).mode is Mode.FAULT
    o = feed(m)
    assert o.mode is Mode.RUNNING and o.start_hold     # re-enabled holding where it stands


def test_servo_off_switch_and_program_stop():
    m = MasterSequence(OperatorMessages(), None, 0.01, enable_settle_cycles=0)
    feed(m)
    assert not feed(m, bits(servo_off=True)).servo_on
    assert feed(m).mode is Mode.RUNNING
    o = m.step(MasterInput(0, bits(program_stop=True), [0.0] * 3, [0.3, 0.2, 0.1], None, False,
                           "", [True] * 3))
    np.testing.assert_allclose(o.setpoint, [0.3, 0.2, 0.1])       # frozen at the last setpoint
    assert feed(m).setpoint is None
