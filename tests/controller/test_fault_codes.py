"""Fault latch: latched until an acknowledge edge with no cause present."""

from controller.fault_codes import Fault, FaultLatch


def test_latch_keeps_first_record_and_all_causes():
    latch = FaultLatch()
    assert latch.trip(Fault.WATCHDOG, "status 0x08", 10)
    assert not latch.trip(Fault.WATCHDOG, "again", 20)
    latch.trip(Fault.ENCODER_JUMP, "joint 2", 30)
    assert latch.latched == Fault.WATCHDOG | Fault.ENCODER_JUMP
    assert [(r.fault, r.t_ms) for r in latch.history] == [(Fault.WATCHDOG, 10), (Fault.ENCODER_JUMP, 30)]
    assert "watchdog" in latch.describe() and "encoder jump" in latch.describe()


def test_acknowledge_needs_an_edge_and_no_cause_present():
    latch = FaultLatch()
    latch.acknowledge(pressed=False)
    latch.trip(Fault.POWER_FAIL)
    assert not latch.acknowledge(True, present=[Fault.POWER_FAIL])   # cause still there
    assert not latch.acknowledge(True, present=[])                   # held, no new edge
    assert not latch.acknowledge(False, present=[])
    assert latch.active
    assert latch.acknowledge(True, present=[])
    assert not latch.active


def test_button_held_at_start_is_not_an_acknowledge():
    latch = FaultLatch()
    latch.trip(Fault.EMERGENCY_STOP)
    assert not latch.acknowledge(True)
    assert latch.active
