"""Lost CAN frames in one process (the virtual bus, served in lockstep: a
lost frame is known at once): CPU_2 sends a lost access again within the
cycle and counts it; the control is the same as without losses; only an
access lost on every attempt is fatal."""

from __future__ import annotations

import numpy as np

from controller.fault_codes import Fault
from station.in_process import InProcessRunner

Q0 = np.array([0.7853, -0.7853, -0.524])


def sine(t):
    return Q0 + np.array([0.1, 0.05, -0.05]) * np.sin(2 * np.pi * 0.5 * t)


def run(faults=None, seconds=1.5):
    with InProcessRunner(transport="virtual-can", faults=faults) as r:
        rec = r.run(sine, seconds)
        # the register client's own count of transaction timeouts
        return rec, r.cycle.lost_transactions, r.client.stats.timeouts


def test_lost_frames_are_resent_counted_and_change_nothing():
    clean, lost0, dropped0 = run()
    lossy, lost, dropped = run([{"kind": "can_drop", "probability": 0.1, "start_ms": 200}])
    assert lost0 == dropped0 == 0
    assert lost == dropped > 100                  # about 20 frames a cycle, 10 % lost
    assert lossy.faults.max() == 0 and lossy.servo_on.all()
    np.testing.assert_array_equal(lossy.q_measured, clean.q_measured)
    np.testing.assert_array_equal(lossy.servo_counts, clean.servo_counts)


def test_an_access_lost_on_every_attempt_is_fatal():
    rec, lost, dropped = run([{"kind": "can_drop", "every": 1, "start_ms": 500,
                               "duration_ms": 1}], seconds=0.6)
    k = int(np.argmax(rec.t >= 0.5))
    assert rec.faults[k] & Fault.BUS_ERROR and not rec.servo_on[k]
    assert "timeout" in rec.fault_history[0].detail
    assert lost == dropped > 0                    # every attempt of that cycle's accesses
