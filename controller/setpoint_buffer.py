"""The buffer task of CPU_2: setpoints from the path planner (CPU_1) to the
controller, state back, and the controller never waits.

The planner side :meth:`SetpointBuffer.put` replaces the pending setpoint
(latest wins; a setpoint overwritten before the controller took it is counted
as ``overwritten``). The controller side :meth:`SetpointBuffer.take` returns
the pending setpoint if there is one, else the last one again and counts the
cycle as stale. Neither side blocks: the lock is tried, not waited for; a
controller that finds it busy treats the cycle as one without a new setpoint.

>>> buf = SetpointBuffer(hold=[0.0, 0.0, 0.0])
>>> buf.put([0.1, 0.0, 0.0])
>>> buf.take()
(array([0.1, 0. , 0. ]), True)
>>> buf.take()
(array([0.1, 0. , 0. ]), False)
>>> buf.stale_count
1
"""

from __future__ import annotations

import math
import threading
from typing import Sequence

import numpy as np

from v15base.errors import UserError

__all__ = ["SetpointBuffer", "check_setpoint"]


def _three_floats(setpoint) -> list | None:
    """The angles of the common setpoints - a float array of 3, or a
    message's three floats (runtime.messages.Joints) - as three Python
    floats; None for anything else (the general path judges it)."""
    if isinstance(setpoint, np.ndarray):
        if setpoint.shape == (3,) and setpoint.dtype == np.float64:
            return setpoint.tolist()
    elif type(setpoint) is list and len(setpoint) == 3 and type(setpoint[0]) is float \
            and type(setpoint[1]) is float and type(setpoint[2]) is float:
        return setpoint
    return None


def check_setpoint(setpoint: Sequence[float], joint_min=None, joint_max=None) -> np.ndarray:
    """A setpoint as a float array of 3, or UserError naming what is wrong."""
    abc = _three_floats(setpoint)
    if abc is not None:
        # the common case, checked with plain floats (called every cycle)
        a, b, c = abc
        if (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)
                and (joint_min is None or (joint_min[0] <= a and joint_min[1] <= b
                                           and joint_min[2] <= c))
                and (joint_max is None or (a <= joint_max[0] and b <= joint_max[1]
                                           and c <= joint_max[2]))):
            return np.array(abc, dtype=float)
    try:
        s = np.array(setpoint, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError, RecursionError):
        raise UserError(f"setpoint {setpoint!r} is not numeric") from None
    if s.shape != (3,):
        raise UserError(f"setpoint: expected 3 joint angles, got {s.size}")
    if not np.all(np.isfinite(s)):
        raise UserError(f"setpoint {s.tolist()} is not finite")
    for j in range(3):
        if joint_min is not None and s[j] < joint_min[j]:
            raise UserError(f"setpoint joint {j + 1} = {s[j]} rad is below its limit {joint_min[j]}")
        if joint_max is not None and s[j] > joint_max[j]:
            raise UserError(f"setpoint joint {j + 1} = {s[j]} rad is above its limit {joint_max[j]}")
    return s


class SetpointBuffer:
    """One-slot, non-blocking setpoint exchange with stale counting.

    :param hold: the setpoint used until the first one arrives.
    :param joint_min, joint_max: optional limits a setpoint must respect.
    """

    def __init__(self, hold: Sequence[float], joint_min=None, joint_max=None) -> None:
        self._lock = threading.Lock()
        self._last = check_setpoint(hold)
        self._pending: np.ndarray | None = None
        self._pending_based: int | None = None
        self._based_from: int | None = None    # setpoints based on earlier states are out of date
        self.outdated = 0
        self.joint_min = None if joint_min is None else tuple(float(x) for x in joint_min)
        self.joint_max = None if joint_max is None else tuple(float(x) for x in joint_max)
        self.stale_count = 0
        self.fresh_count = 0
        self.overwritten = 0
        self._state = None

    # ---- planner side ----

    def put(self, setpoint: Sequence[float], based_ms: int | None = None) -> None:
        """Hand a new setpoint to the controller (validated; a bad one changes
        nothing). ``based_ms``: the time of the controller state the planner
        knew when it made it (None: not said)."""
        s = check_setpoint(setpoint, self.joint_min, self.joint_max)
        with self._lock:
            if self._pending is not None:
                self.overwritten += 1
            self._pending = s
            self._pending_based = based_ms

    def state(self):
        """The last state the controller passed back (or None)."""
        return self._state

    # ---- controller side ----

    def take(self) -> tuple[np.ndarray, bool]:
        """(setpoint, fresh): never waits; a cycle without a new one is stale."""
        if self._lock.acquire(blocking=False):
            try:
                s, self._pending = self._pending, None
                based = self._pending_based
            finally:
                self._lock.release()
            if s is not None and based is not None and self._based_from is not None \
                    and based < self._based_from:
                self.outdated += 1          # planned before the planner knew of the hold
                s = None
        else:
            s = None
        if s is None:
            self.stale_count += 1
            return self._last.copy(), False
        self.fresh_count += 1
        self._last = s
        return s.copy(), True

    def hold(self, setpoint: Sequence[float], drop_pending: bool = True) -> None:
        """Controller side: the setpoint reused when none is new becomes
        ``setpoint`` (a switch, a re-enable hold the current posture); with
        ``drop_pending`` a setpoint not yet taken is discarded too."""
        s = check_setpoint(setpoint)
        self._last = s
        if drop_pending and self._lock.acquire(blocking=False):
            try:
                self._pending = None
            finally:
                self._lock.release()

    def outdate(self, t_ms: int) -> None:
        """Controller side: the controller holds the arm, or homing re-based
        its angles, at ``t_ms``: a setpoint planned on an earlier state (its
        ``based_ms`` before ``t_ms``) does not know of it and is dropped when
        it arrives (counted in ``outdated``; the cycle is stale)."""
        self._based_from = int(t_ms)

    @property
    def last(self) -> np.ndarray:
        return self._last.copy()

    def publish_state(self, state) -> None:
        """Controller side: the state to pass back to the planner."""
        self._state = state
