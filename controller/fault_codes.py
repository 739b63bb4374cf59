"""Fatal errors of CPU_2: what trips them, the latch, and the acknowledge.

A fatal error opens the servo enable relays in the same cycle it is seen
(the control cycle does that; this module only decides). The fault stays
latched, with the time and detail of each cause, until the operator presses
error acknowledge (a rising edge of that binary input) while no cause is
still present; only then may the servos be enabled again.

>>> latch = FaultLatch()
>>> latch.trip(Fault.EMERGENCY_STOP, "input set", t_ms=120)
True
>>> latch.acknowledge(pressed=True, present=[Fault.EMERGENCY_STOP])
False
>>> latch.acknowledge(pressed=False, present=[])
False
>>> latch.acknowledge(pressed=True, present=[])
True
>>> latch.active
False
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Iterable

__all__ = ["Fault", "FaultLatch", "FaultRecord"]


class Fault(enum.IntFlag):
    """Causes of a fatal error (bit flags, so a cycle's faults fit one integer)."""

    EMERGENCY_STOP = 1 << 0
    POWER_FAIL = 1 << 1
    INTERFACE_FAILURE = 1 << 2      # status bit 0: card <-> amplifier interface
    WATCHDOG = 1 << 3               # status bit 3: watchdog count-down reached zero
    ENCODER_JUMP = 1 << 4           # a count change beyond the motor's physical limit
    BUS_ERROR = 1 << 5              # a register access was refused
    HOMING_FAILED = 1 << 6          # a joint's home edge or reference pulse not found
    SETPOINT_STEP = 1 << 7          # a new setpoint steps further than the joints can follow
    SETPOINT_RANGE = 1 << 8         # a new setpoint outside the joint range less the loop's margin
    FOLLOWING_ERROR = 1 << 9        # a joint further from its setpoint than the loop can explain
    SERVO_POWER = 1 << 10           # servo power read back differs from the relays' command
    JOINT_RANGE = 1 << 11           # a homed joint measured outside the robot's joint range

    @property
    def label(self) -> str:
        return (self.name or str(int(self))).lower().replace("_", " ")


@dataclass(frozen=True)
class FaultRecord:
    fault: Fault
    t_ms: int
    detail: str


class FaultLatch:
    """Latched fatal errors and the acknowledge that clears them."""

    def __init__(self) -> None:
        self.latched = Fault(0)
        self.history: list[FaultRecord] = []
        self._ack_was_pressed = True   # a held button at start is not an edge

    @property
    def active(self) -> bool:
        return bool(self.latched)

    def trip(self, fault: Fault, detail: str = "", t_ms: int = 0) -> bool:
        """Latch a cause. True if it is new (not already latched)."""
        new = not (self.latched & fault)
        self.latched |= fault
        if new:
            self.history.append(FaultRecord(fault, int(t_ms), detail))
        return new

    def acknowledge(self, pressed: bool, present: Iterable[Fault] = ()) -> bool:
        """Feed the error acknowledge input once per cycle. Clears the latch on
        a rising edge if no cause is still present; True when it cleared."""
        edge = pressed and not self._ack_was_pressed
        self._ack_was_pressed = bool(pressed)
        if not edge or not self.active:
            return False
        still = Fault(0)
        for f in present:
            still |= f
        if still:
            return False
        self.latched = Fault(0)
        return True

    def describe(self) -> str:
        if not self.active:
            return "no fault"
        return ", ".join(f.label for f in Fault if f & self.latched)
