"""Homing of one joint, the io.md procedure as a state machine stepped once
per control cycle.

After power-up the encoder counts mean nothing; the home status register
tells which side of its home edge each joint is on (side bit: 0 = positive
side, 1 = negative side) and, once the latch is enabled, drops the joint's
latch bit on the motor encoder's reference pulse. Per joint:

1. SEEK: drive towards the home edge (negative if on the positive side, else
   positive) at the seek speed until the side bit flips.
2. APPROACH: home is always approached from the negative side, slowly: if the
   side bit reads 1, drive positive at the approach speed until it reads 0
   (io.md's "drive back"). If the fast seek itself ended on the positive side
   (it came from the negative side), first retreat at the approach speed until
   the bit reads 1, then approach: the stop past the edge is then always the
   same small distance, whatever side the joint started on (choice; io.md
   does not say how fast).
3. LATCH: enable the home latch (one cycle for the write to take effect).
4. CREEP: drive negative at the creep speed until the latch bit drops.
5. ZERO: zero the software encoder at the reference pulse and hold. The bit is
   seen up to one cycle after the pulse; the pulse is taken half of the last
   cycle's motion back (``latch_correction``), which halves the worst error.

The machine works on the joint's angle in whatever coordinates the cycle
uses (unhomed: counts from power-up); it only ever moves its own joint's
setpoint, by ramps the PI law tracks.

>>> h = JointHoming(joint=0, speeds=HomingSpeeds(), period_s=0.01)
>>> h.step(side_negative=False, latched=False, q=0.0, setpoint=0.0).phase
<Phase.SEEK: 'seek'>
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from v15base.errors import UserError

__all__ = ["HomingCommand", "HomingSpeeds", "JointHoming", "Phase"]


class Phase(enum.Enum):
    START = "start"
    SEEK = "seek"
    RETREAT = "retreat"
    APPROACH = "approach"
    LATCH = "latch"
    CREEP = "creep"
    DONE = "done"
    FAILED = "failed"


@dataclass(frozen=True)
class HomingSpeeds:
    """Joint speeds (rad/s) of the homing phases and the limits of a search.

    The creep speed keeps the reference pulse's position error small: at
    0.0157 rad/s (1/4 motor revolution per second) the joint moves 10 counts
    per 10 ms cycle. ``max_travel`` (rad) and ``timeout_s`` end a search that
    finds no edge (a broken switch) with a homing failure.
    """

    seek: float = 0.15
    approach: float = 0.01
    creep: float = 0.0157
    max_travel: float = 1.5
    timeout_s: float = 60.0
    latch_correction: bool = True

    def validated(self) -> "HomingSpeeds":
        for name in ("seek", "approach", "creep", "max_travel", "timeout_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0):
                raise UserError(f"homing {name} = {v!r} must be a positive number")
        if self.seek > 1.0:
            raise UserError(f"homing seek speed {self.seek} rad/s is above 1 rad/s")
        return self


@dataclass(frozen=True)
class HomingCommand:
    """What the machine asks of the cycle this period."""

    phase: Phase
    setpoint: float            # the joint's setpoint (rad, cycle coordinates)
    latch_enable: bool         # home latch of this joint enabled
    zero_at: float | None = None   # zero the encoder: pulse at this measured angle
    message: str | None = None     # homing status message for the operator


class JointHoming:
    """The homing state machine of one joint."""

    def __init__(self, joint: int, speeds: HomingSpeeds, period_s: float) -> None:
        self.joint = joint
        self.speeds = speeds.validated()
        self.period_s = float(period_s)
        self.phase = Phase.START
        self._dir = 0.0
        self._sp = 0.0
        self._start_q = 0.0
        self._t = 0.0
        self._last_q: float | None = None
        self.failure: str | None = None

    @property
    def done(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAILED)

    def _enter(self, phase: Phase, direction: float, q: float, msg: str) -> str:
        self.phase = phase
        self._dir = direction
        # ramps start where the joint is, so a reversal does not wait for the
        # setpoint's lead to be eaten up
        self._sp = q
        return f"joint {self.joint + 1}: {msg}"

    def _fail(self, why: str) -> HomingCommand:
        self.phase = Phase.FAILED
        self.failure = why
        return HomingCommand(Phase.FAILED, self._sp, False, None,
                             f"joint {self.joint + 1}: homing failed: {why}")

    def step(self, side_negative: bool, latched: bool, q: float, setpoint: float) -> HomingCommand:
        """One cycle: the joint's side and latch bits, measured angle and the
        setpoint in use; returns this cycle's command."""
        sp = self.speeds
        msg = None
        if self.phase is Phase.START:
            self._start_q = q
            self._t = 0.0
            if side_negative:
                msg = self._enter(Phase.SEEK, +1.0, setpoint,
                                  "negative side of home edge, seeking in positive direction")
            else:
                msg = self._enter(Phase.SEEK, -1.0, setpoint,
                                  "positive side of home edge, seeking in negative direction")
            self._sp = setpoint
        elif self.phase in (Phase.DONE, Phase.FAILED):
            return HomingCommand(self.phase, setpoint, False)
        else:
            self._t += self.period_s
            if self._t > sp.timeout_s:
                return self._fail(f"no result within {sp.timeout_s} s in phase {self.phase.value}")
            if abs(q - self._start_q) > sp.max_travel:
                return self._fail(f"travelled {abs(q - self._start_q):.3f} rad without finding home")
            if self.phase is Phase.SEEK:
                crossed = side_negative != (self._dir > 0)
                if crossed:
                    if side_negative:
                        msg = self._enter(Phase.APPROACH, +1.0, q, "edge passed, approaching from negative side")
                    else:
                        msg = self._enter(Phase.RETREAT, -1.0, q, "edge passed, retreating for a slow approach")
            elif self.phase is Phase.RETREAT:
                if side_negative:
                    msg = self._enter(Phase.APPROACH, +1.0, q, "approaching home edge slowly")
            elif self.phase is Phase.APPROACH:
                if not side_negative:
                    msg = self._enter(Phase.LATCH, 0.0, q, "at home edge, latch enabled")
            elif self.phase is Phase.LATCH:
                msg = self._enter(Phase.CREEP, -1.0, q, "creeping to the reference pulse")
            elif self.phase is Phase.CREEP:
                if latched:
                    moved = 0.0 if self._last_q is None else q - self._last_q
                    pulse = q - 0.5 * moved if sp.latch_correction else q
                    self.phase = Phase.DONE
                    self._last_q = q
                    return HomingCommand(Phase.DONE, q, False, pulse,
                                         f"joint {self.joint + 1}: homed")
        speed = {Phase.SEEK: sp.seek, Phase.RETREAT: sp.approach, Phase.APPROACH: sp.approach,
                 Phase.CREEP: sp.creep}.get(self.phase, 0.0)
        self._sp += self._dir * speed * self.period_s
        self._last_q = q
        latch = self.phase in (Phase.LATCH, Phase.CREEP)
        return HomingCommand(self.phase, self._sp, latch, None, msg)
