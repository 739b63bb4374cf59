"""The master task of CPU_2: start-up in order, homing, and the three operator
connections (hardware status, homing status, dialogue).

The sequence is a state machine the control cycle steps once per period with
what it read; it answers with what the cycle must do (servo power, where the
setpoint comes from, the home latch, an encoder to zero):

    INIT -> [WAIT_START] -> ENABLING -> HOMING (joints 1, 2, 3 in turn) -> RUNNING
    any -> FAULT (a fatal error is latched) -> ENABLING once acknowledged
    RUNNING -> SERVO_OFF (servo off switch) -> ENABLING when released

- INIT: the cycle has written the hardware to a safe state (relays open, D/A
  0, latch disabled, outputs set, watchdog reloaded).
- WAIT_START (option ``wait_for_start``): the operator presses program start.
- ENABLING: relays closed; ``enable_settle_cycles`` periods for the relays to
  pull in and the brakes of joints 2 and 3 to lift, holding the posture.
- HOMING: each joint not yet homed runs :class:`~controller.homing.JointHoming`
  while the others hold.
- RUNNING: the setpoint comes from the buffer; program stop freezes it.

>>> from controller.status_bits import IoBits
>>> m = MasterSequence(OperatorMessages(), homing_speeds=None, period_s=0.01)
>>> bits = IoBits((0, 0), {name: False for name in ("program_start", "servo_off", "program_stop", "air_off")})
>>> m.step(MasterInput(0, bits, [0.0] * 3, [0.0] * 3, None, False, "", [True] * 3)).mode
<Mode.ENABLING: 'enabling'>
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from controller.homing import HomingSpeeds, JointHoming, Phase

__all__ = ["ENABLE_SETTLE_CYCLES", "MasterInput", "MasterOutput", "MasterSequence", "Mode",
           "OperatorMessages"]

# periods the controller holds the posture after closing the relays (ENABLING):
# the relays pull in and the brakes of joints 2 and 3 lift
ENABLE_SETTLE_CYCLES = 2


class Mode(enum.Enum):
    INIT = "init"
    WAIT_START = "wait_start"
    ENABLING = "enabling"
    HOMING = "homing"
    RUNNING = "running"
    SERVO_OFF = "servo_off"
    FAULT = "fault"

    @property
    def code(self) -> int:
        return _MODE_CODES[self]


_MODE_CODES = {m: i for i, m in enumerate(Mode)}


@dataclass(frozen=True)
class Message:
    t_ms: int
    channel: str      # "dialogue", "homing" or "status"
    text: str


class OperatorMessages:
    """The master's three connections to the operator interface, in memory:
    every message is kept and handed to ``sink`` (e.g. a publisher) if given."""

    CHANNELS = ("dialogue", "homing", "status")

    def __init__(self, sink: Callable[[Message], None] | None = None) -> None:
        self.log: list[Message] = []
        self.sink = sink

    def post(self, t_ms: int, channel: str, text: str) -> None:
        if channel not in self.CHANNELS:
            raise ValueError(f"unknown operator channel {channel!r}")
        msg = Message(int(t_ms), channel, text)
        self.log.append(msg)
        if self.sink is not None:
            self.sink(msg)

    def of(self, channel: str) -> list[str]:
        return [m.text for m in self.log if m.channel == channel]


@dataclass(slots=True)
class MasterInput:
    t_ms: int
    bits: object                  # IoBits
    q: Sequence[float]            # measured joint angles (cycle coordinates)
    setpoint: Sequence[float]     # setpoint applied last cycle
    home_status: int | None       # card 0 home status, when asked for
    fault_active: bool
    fault_text: str
    homed: Sequence[bool]


@dataclass(slots=True)
class MasterOutput:
    mode: Mode
    servo_on: bool
    setpoint: np.ndarray | None = None      # None: from the setpoint buffer
    latch_enable: int = 0                   # lower four bits of home latch enable
    zero: tuple[int, float] | None = None   # (joint, angle of its reference pulse)
    want_home_status: bool = False          # read home status next cycle
    start_hold: bool = False                # reset the law bumpless, hold q
    failure: str | None = None              # homing failed: the cycle latches a fault


class MasterSequence:
    """Start-up, homing and recovery sequencing (see the module text)."""

    def __init__(self, messages: OperatorMessages, homing_speeds: HomingSpeeds | None,
                 period_s: float, *, wait_for_start: bool = False,
                 enable_settle_cycles: int = ENABLE_SETTLE_CYCLES, homing_order: Sequence[int] = (0, 1, 2)) -> None:
        self.messages = messages
        self.homing_speeds = (homing_speeds or HomingSpeeds()).validated()
        self.period_s = period_s
        self.wait_for_start = wait_for_start
        self.enable_settle_cycles = int(enable_settle_cycles)
        self.homing_order = tuple(homing_order)
        self.mode = Mode.INIT
        self._settle = 0
        self._homing: JointHoming | None = None
        self._hold: np.ndarray | None = None
        self._frozen: np.ndarray | None = None
        self._start_was = True
        self._inputs_seen: dict[str, bool] = {}
        self._bits_seen = None

    def _say(self, t: int, text: str, channel: str = "dialogue") -> None:
        self.messages.post(t, channel, text)

    def _to(self, mode: Mode, t: int, text: str | None = None) -> None:
        self.mode = mode
        if text:
            self._say(t, text)

    def step(self, x: MasterInput) -> MasterOutput:
        """One period of the sequence."""
        t = x.t_ms
        self._report_inputs(x)
        start_edge = x.bits.inputs["program_start"] and not self._start_was
        self._start_was = x.bits.inputs["program_start"]

        if x.fault_active:
            if self.mode is not Mode.FAULT:
                if self._homing is not None and self.mode is Mode.HOMING:
                    self._say(t, f"joint {self._homing.joint + 1}: homing interrupted", "homing")
                self._homing = None
                self._frozen = None
                self._to(Mode.FAULT, t, f"fatal error: {x.fault_text}; servo power off. "
                                        "Clear the cause, then press error acknowledge.")
            return MasterOutput(Mode.FAULT, servo_on=False)
        if self.mode is Mode.FAULT:
            self._to(Mode.ENABLING, t, "error acknowledged; switching servo power on")
            self._settle = 0

        if self.mode is Mode.INIT:
            self._say(t, "hardware initialised", "status")
            if self.wait_for_start:
                self._to(Mode.WAIT_START, t, "press program start to switch servo power on")
                return MasterOutput(Mode.WAIT_START, servo_on=False)
            self._to(Mode.ENABLING, t, "switching servo power on")
            self._settle = 0
        if self.mode is Mode.WAIT_START:
            if not start_edge:
                return MasterOutput(Mode.WAIT_START, servo_on=False)
            self._to(Mode.ENABLING, t, "switching servo power on")
            self._settle = 0
        if self.mode is Mode.SERVO_OFF:
            if x.bits.inputs["servo_off"]:
                return MasterOutput(Mode.SERVO_OFF, servo_on=False)
            self._to(Mode.ENABLING, t, "servo off released; switching servo power on")
            self._settle = 0
        if x.bits.inputs["servo_off"] and self.mode is not Mode.SERVO_OFF:
            self._homing = None
            self._frozen = None
            self._to(Mode.SERVO_OFF, t, "servo off switch set: servo power off")
            return MasterOutput(Mode.SERVO_OFF, servo_on=False)

        if self.mode is Mode.ENABLING:
            start = self._settle == 0
            if start:
                self._hold = np.array(x.q, dtype=float)
            if self._settle < self.enable_settle_cycles:
                self._settle += 1
                return MasterOutput(Mode.ENABLING, True, self._hold.copy(), start_hold=start)
            if all(x.homed):
                self._to(Mode.RUNNING, t, "controller running")
                return MasterOutput(Mode.RUNNING, True, None, start_hold=start)
            self._to(Mode.HOMING, t, "homing joints " + ", ".join(
                str(j + 1) for j in self.homing_order if not x.homed[j]))
            self._homing = None
            self._hold = np.array(x.setpoint if not start else x.q, dtype=float)
            if start:
                return MasterOutput(Mode.HOMING, True, self._hold.copy(), start_hold=True,
                                    want_home_status=True)

        if self.mode is Mode.HOMING:
            return self._homing_step(x)

        # RUNNING
        if x.bits.inputs["program_stop"]:
            if self._frozen is None:
                self._frozen = np.array(x.setpoint, dtype=float)
                self._say(t, "program stop: holding the setpoint")
            return MasterOutput(Mode.RUNNING, True, self._frozen.copy())
        if self._frozen is not None:
            self._frozen = None
            self._say(t, "program stop released: following the path planner")
        return MasterOutput(Mode.RUNNING, True, None)

    def _homing_step(self, x: MasterInput) -> MasterOutput:
        t = x.t_ms
        if x.home_status is None:   # the cycle reads home status from the next period on
            return MasterOutput(Mode.HOMING, True, self._hold.copy(), want_home_status=True)
        if self._homing is None:
            todo = [j for j in self.homing_order if not x.homed[j]]
            if not todo:
                self._to(Mode.RUNNING, t, "homing complete; controller running")
                self._say(t, "all joints homed", "homing")
                return MasterOutput(Mode.RUNNING, True, None)
            self._homing = JointHoming(todo[0], self.homing_speeds, self.period_s)
        h = self._homing
        j = h.joint
        cmd = h.step(side_negative=bool(x.home_status >> (4 + j) & 1),
                     latched=not (x.home_status >> j & 1),
                     q=float(x.q[j]), setpoint=float(self._hold[j]))
        if cmd.message:
            self._say(t, cmd.message, "homing")
        if cmd.phase is Phase.FAILED:
            self._homing = None
            return MasterOutput(Mode.HOMING, False, self._hold.copy(),
                                failure=f"joint {j + 1}: {h.failure}")
        self._hold[j] = cmd.setpoint
        zero = None
        if cmd.phase is Phase.DONE:
            zero = (j, cmd.zero_at)
            self._homing = None
        latch = (1 << j) if cmd.latch_enable else 0
        return MasterOutput(Mode.HOMING, True, self._hold.copy(), latch_enable=latch,
                            zero=zero, want_home_status=True)

    def home_offset_changed(self, joint: int, shift: float) -> None:
        """The cycle re-based joint ``joint``'s angle by ``shift`` (homing):
        move the held setpoint with it so the joint does not move."""
        if self._hold is not None:
            self._hold[joint] += shift
        if self._frozen is not None:
            self._frozen[joint] += shift

    def _report_inputs(self, x: MasterInput) -> None:
        """Hardware status connection: binary inputs and status bits as they change."""
        if x.bits is self._bits_seen:
            return
        self._bits_seen = x.bits
        levels = dict(x.bits.inputs)
        levels["interface failure (status bit 0)"] = x.bits.interface_failure
        levels["watchdog expired (status bit 3)"] = x.bits.watchdog_expired
        for name, on in levels.items():
            if self._inputs_seen.get(name, False) != on:
                self.messages.post(x.t_ms, "status", f"{name.replace('_', ' ')}: {'on' if on else 'off'}")
        self._inputs_seen = levels
