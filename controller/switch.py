"""The switch controller task of CPU_2: change the running controller law
without a jump.

While the servos are on, a switch (1) freezes the setpoint at the joint
angles measured when it starts and drops any pending planner setpoint,
(2) lets the old law hold them for ``hold_cycles`` periods while the old
law's devices close and the new one's open (laws may offer ``close()`` /
``open()``), (3) starts the new law bumpless from the held posture and the
servo counts being output, so the first output of the new law equals the last
of the old. With the servos off (fault, servo off switch) a switch is
immediate; during homing it waits until homing is done.

>>> from controller.law import make_law
>>> sw = ControllerSwitch(hold_cycles=1)
>>> sw.request(make_law("pi"))
>>> sw.pending is not None
True
"""

from __future__ import annotations

import numpy as np

from controller.law_protocol import ControllerLaw, HoldState
from v15base.errors import UserError

__all__ = ["ControllerSwitch"]


class ControllerSwitch:
    def __init__(self, hold_cycles: int = 2) -> None:
        if isinstance(hold_cycles, bool) or not isinstance(hold_cycles, int) or hold_cycles < 0:
            raise UserError(f"switch hold_cycles = {hold_cycles!r} must be an integer >= 0")
        self.hold_cycles = hold_cycles
        self.pending: ControllerLaw | None = None
        self._left = 0
        self.q_hold: np.ndarray | None = None

    @property
    def holding(self) -> bool:
        return self.q_hold is not None

    def request(self, law: ControllerLaw) -> None:
        """Queue a switch to ``law`` (replaces a queued one not yet started)."""
        if not isinstance(law, ControllerLaw):
            raise UserError(f"{type(law).__name__} is not a controller law")
        if self.holding:
            raise UserError("a controller switch is already in progress")
        self.pending = law

    def begin(self, q) -> np.ndarray:
        """Start the hold at the measured angles; returns the hold setpoint."""
        self.q_hold = np.array(q, dtype=float)
        self._left = self.hold_cycles
        return self.q_hold.copy()

    def tick(self) -> bool:
        """One held period passed; True when the new law should take over."""
        if self._left > 0:
            self._left -= 1
        return self._left == 0

    def complete(self, old: ControllerLaw, servo_counts, q=None) -> ControllerLaw:
        """Close the old law's devices, open the new one's, start it bumpless."""
        new, self.pending = self.pending, None
        q0 = self.q_hold if self.q_hold is not None else np.asarray(q, dtype=float)
        for law, hook in ((old, "close"), (new, "open")):
            f = getattr(law, hook, None)
            if callable(f):
                f()
        new.reset(HoldState(q=q0, servo_counts=None if servo_counts is None
                            else np.asarray(servo_counts, dtype=np.int64)))
        self.q_hold = None
        return new
