"""Setpoint buffer: never waits, reuses the last setpoint and counts stale cycles."""

import threading

import numpy as np
import pytest

from controller.setpoint_buffer import SetpointBuffer
from v15base.errors import UserError


def test_fresh_then_stale():
    buf = SetpointBuffer(hold=[0.0, 0.0, 0.0])
    s, fresh = buf.take()
    assert not fresh and s.tolist() == [0.0, 0.0, 0.0]
    buf.put([0.1, 0.2, 0.3])
    assert buf.take()[1]
    s, fresh = buf.take()
    assert not fresh and s.tolist() == [0.1, 0.2, 0.3]
    assert (buf.stale_count, buf.fresh_count) == (2, 1)


def test_latest_wins_and_overwrites_are_counted():
    buf = SetpointBuffer(hold=[0.0] * 3)
    buf.put([0.1, 0, 0])
    buf.put([0.2, 0, 0])
    assert buf.take()[0][0] == 0.2
    assert buf.overwritten == 1


def test_take_does_not_wait_for_a_busy_planner():
    buf = SetpointBuffer(hold=[0.0] * 3)
    buf.put([0.1, 0, 0])
    buf._lock.acquire()          # the planner side in the middle of a put
    try:
        done = []
        t = threading.Thread(target=lambda: done.append(buf.take()))
        t.start()
        t.join(timeout=1.0)
        assert done and done[0][1] is False    # returned at once, stale
    finally:
        buf._lock.release()
    assert buf.take()[1]                        # picked up the next cycle


@pytest.mark.parametrize("bad, word", [([0.1, 0.2], "3 joint"), ([0.1, np.nan, 0], "finite"),
                                       (["a", 0, 0], "numeric"), ([0, 5.0, 0], "joint 2")])
def test_bad_setpoint_refused_and_nothing_changes(bad, word):
    buf = SetpointBuffer(hold=[0.0] * 3, joint_min=[-3, -2.3, -2.4], joint_max=[3, 0.6, 1.4])
    buf.put([0.1, 0, 0])
    with pytest.raises(UserError, match=word):
        buf.put(bad)
    assert buf.take()[0].tolist() == [0.1, 0, 0]
