"""The controller task of CPU_2: one control cycle per period, talking to the
I/O hardware only through the register protocol (a RegisterClient over any
transport).

One cycle, in this order (docs/controller.md, "the control cycle"):

1. one read transaction: both cards' status registers, then the watchdog
   reloads (0xff, both cards), the binary input latch strobe and the input
   bytes, the encoder counters of joints 1-3 (and the home status while
   homing). Status is read before the reload so that an expiry since the
   last cycle is seen.
2. software encoder counts (rollover handled, jumps checked), joint angles.
3. fatal errors: emergency stop, power fail, status bit 0 or 3 on either
   card, an encoder jump, a refused register access; the drive's
   supervision (servo power read back against the relays' command, the
   following error, a homed joint outside its range); the acknowledge input.
4. the master sequence decides servo power and where the setpoint comes from
   (start-up, homing, the setpoint buffer, a controller switch hold).
5. the selected controller law: servo counts (0 while the servos are off).
6. one write transaction: the three servo drivers, then (only when they
   change) the servo enable relays, the home latch enable and the binary
   outputs (enable controller lamp, error lamp, brake, gripper, ...).

A fatal error seen in step 1-3 opens the relays in step 6 of the same cycle.

A cycle wired to the emulated hardware: station.in_process.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.calibration import calibration
from controller.fault_codes import Fault, FaultLatch
from controller.follow_limits import RANGE_SLACK, follow_limits
from controller.homing import HomingSpeeds
from controller.joint_angles import JointAngles
from controller.law import make_law
from controller.law_protocol import ControllerLaw, HoldState
from controller.master import (ENABLE_SETTLE_CYCLES, MasterInput, MasterSequence, Mode,
                               OperatorMessages)
from controller.pi_law import PiGains
from controller.setpoint_buffer import SetpointBuffer
from controller.software_encoder import SoftwareEncoder, max_counts_per_cycle
from controller.status_bits import INPUT_BYTES, IoBits, encode_outputs
from controller.switch import ControllerSwitch
from hil_interface import addresses as A
from hil_interface.registers import RegisterOp, RegisterRead, RegisterResult, RegisterWrite
from robot_model.parameters import load_robot
from v15base.errors import UserError

__all__ = ["CycleResult", "ControlCycle", "period_bounds_ms"]

WATCHDOG_RELOAD = A.WATCHDOG_FULL
_ZERO_COUNTS = np.zeros(3, dtype=np.int64)
_FATAL_FROM_IO = (Fault.EMERGENCY_STOP, Fault.POWER_FAIL, Fault.INTERFACE_FAILURE, Fault.WATCHDOG)
_POWER_CUT_BY_CARD = int(Fault.INTERFACE_FAILURE | Fault.WATCHDOG)   # the card opens its relays
# a setpoint late by a few cycles may step that many cycles' worth (real time:
# a planner period missed), never more
MAX_STEP_CYCLES = 3


def period_bounds_ms(robot="v15") -> tuple[int, int]:
    """Allowed controller periods (ms): whole milliseconds (the 1 ms time
    stamp and plant clock), shorter than the watchdog's 0xff time by at least
    one millisecond (the watchdog is reloaded once per cycle)."""
    return 1, int(np.ceil(calibration(robot).watchdog_full_scale_ms)) - 1


@dataclass(slots=True)
class CycleResult:
    """What one cycle saw and did (the state passed back through the buffer)."""

    t_ms: int
    q: np.ndarray              # measured joint angles (rad)
    setpoint: np.ndarray       # setpoint applied (rad)
    fresh: bool                # a new setpoint arrived for this cycle
    servo_counts: np.ndarray   # written to the servo drivers
    servo_on: bool             # relays commanded closed
    faults: int                # latched Fault bits
    mode: Mode
    holding: bool = False      # the setpoint is the controller's hold, not the planner's


class ControlCycle:
    """CPU_2's controller with its setpoint buffer, fault latch, master
    sequence and controller switch.

    :param client: a RegisterClient (``read``, ``write``, ``transact``).
    :param robot: robot name of robots.toml (or a Robot).
    :param law: the controller law (default: the PI law of the robot).
    :param period_ms: controller period (whole ms, see :func:`period_bounds_ms`).
    :param known_posture: start homed: the joint angles the arm is known to
        stand at now (encoders zeroed there); None runs the homing procedure.
    :param wait_for_start: wait for the program start input before servo power.
    :param enable_settle_cycles: periods to hold after closing the relays.
    :param jump_margin: encoder jump threshold over the physical limit.
    :param can_retries: a register access lost on the bus (over CAN: a
        transaction timeout) is sent again up to this many times within the
        cycle (counted in ``lost_transactions``); still lost, it is a fatal
        error like a refused access.
    :param step_guard: refuse a new setpoint that steps further from the
        last one (or from the held posture, the first after a hold) than the
        loop can follow (controller.follow_limits): the SETPOINT_STEP fault,
        the last good setpoint held; and latch FOLLOWING_ERROR when a joint is
        further from its setpoint than the loop can explain. Always on in
        CPU_2; off only for a bench characterisation of the bare loop's step
        response. Laws whose command passes through their own target dynamics
        (``filters_setpoint``: the impedance law) are not guarded.

    The drive's supervision, always on: a new setpoint outside the joint
    range less the loop's margin is refused (SETPOINT_RANGE); a homed joint
    measured leaving the robot's range latches JOINT_RANGE; servo power, read
    back every cycle from the relays' feedback input, must follow the relays'
    command (SERVO_POWER: lost while commanded on, or on while commanded off -
    the relays are then written open again). A fault opens the relays; power
    returns only through error acknowledge and a fresh hold of the present
    posture (the law reset, the integral preset).
    """

    def __init__(self, client, robot="v15", law: ControllerLaw | None = None, period_ms: int = 10,
                 *, known_posture=None, homing_speeds: HomingSpeeds | None = None,
                 homing_order=(0, 1, 2), wait_for_start: bool = False,
                 enable_settle_cycles: int = ENABLE_SETTLE_CYCLES, jump_margin: float = 1.5,
                 switch_hold_cycles: int = 2, messages: OperatorMessages | None = None,
                 can_retries: int = 5, step_guard: bool = True) -> None:
        self.client = client
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.calibration = calibration(self.robot)
        self.period_ms = self._check_period_ms(period_ms)
        if law is None:
            law = make_law("pi", self.robot, PiGains(period=self.period_ms / 1000.0))
        self.law = law
        if abs(self.law.period * 1000.0 - self.period_ms) > 1e-9:
            raise UserError(f"controller period {self.period_ms} ms differs from the law's "
                            f"period {self.law.period * 1000.0:g} ms")
        if isinstance(jump_margin, bool) or not isinstance(jump_margin, (int, float)) \
                or not 1.0 <= jump_margin <= 10.0:
            raise UserError(f"jump_margin = {jump_margin!r}: must be a number in [1, 10]")
        self.jump_margin = float(jump_margin)
        for name, v in (("enable_settle_cycles", enable_settle_cycles),
                        ("switch_hold_cycles", switch_hold_cycles), ("can_retries", can_retries)):
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 1000:
                raise UserError(f"{name} = {v!r}: must be an integer in [0, 1000]")
        if sorted(homing_order) != [0, 1, 2]:
            raise UserError(f"homing_order = {homing_order!r}: an order of the joints 0, 1, 2")
        self.angles = JointAngles.for_robot(self.robot)
        self.encoder: SoftwareEncoder | None = None
        # the range is the cycle's to judge (SETPOINT_RANGE, whatever the source):
        # the buffer checks only that a setpoint is three finite angles
        self.buffer = SetpointBuffer(hold=[0.0, 0.0, 0.0])
        self.faults = FaultLatch()
        self.messages = messages or OperatorMessages()
        self.master = MasterSequence(self.messages, homing_speeds, self.period_ms / 1000.0,
                                     wait_for_start=wait_for_start,
                                     enable_settle_cycles=enable_settle_cycles,
                                     homing_order=homing_order)
        self.switch = ControllerSwitch(switch_hold_cycles)
        self._known_posture = None if known_posture is None else np.asarray(known_posture, float)
        self._pending_params = None
        self.gripper = False
        self.servo_counts = np.zeros(3, dtype=np.int64)
        self.setpoint = np.zeros(3)
        self.q = np.zeros(3)
        self._servo_on = False
        self._written: dict[int, int] = {}
        self._want_home_status = False
        self._initialised = False
        self.cycles = 0
        self.can_retries = int(can_retries)
        self.lost_transactions = 0     # register accesses lost on the bus (each attempt)
        self.refused_steps = 0         # new setpoints refused by the step rule
        self.step_guard = bool(step_guard)
        self._step_ref: np.ndarray | None = None   # the last fresh setpoint applied (or the hold)
        self._ref_age = 0                          # cycles since it was set
        self._outside = [False, False, False]      # homed joints measured outside their range
        self._followed = False                     # this cycle applied the planner's setpoint
        self.hard_min = tuple(float(x) for x in self.robot.joint_min)
        self.hard_max = tuple(float(x) for x in self.robot.joint_max)
        self._set_follow_limits()
        self._build_ops()

    # ---- configuration ----

    def _set_follow_limits(self) -> None:
        """The step rule (controller.follow_limits) at the controller period: the
        largest setpoint change per cycle the joints can follow."""
        lim = follow_limits(self.robot, self.period_ms / 1000.0)
        self.follow = lim
        self._step_bound = None if lim is None else tuple(
            float(x) * (1 + 1e-6) + 1e-12 for x in lim.step)
        self._range = None if lim is None else (
            tuple(float(x) - RANGE_SLACK for x in lim.joint_min),
            tuple(float(x) + RANGE_SLACK for x in lim.joint_max))
        self._following = None if lim is None or lim.following_error is None else tuple(
            float(x) for x in lim.following_error)

    def _refuse(self, last, fault: Fault, detail: str, t: int) -> None:
        """A new setpoint refused: the fault latched (servo power off), the
        last good setpoint held."""
        self.refused_steps += 1
        self.buffer.hold(last, drop_pending=True)
        self.faults.trip(fault, f"{detail}; the last good setpoint is held", t)
        self.messages.post(t, "status", f"setpoint refused: {detail}")

    def _outside_range(self, setpoint) -> int | None:
        """The first joint of a new setpoint outside the range less the margin."""
        if self._range is None:
            return None
        lo, hi = self._range
        a = setpoint.tolist() if isinstance(setpoint, np.ndarray) else list(setpoint)
        if lo[0] <= a[0] <= hi[0] and lo[1] <= a[1] <= hi[1] and lo[2] <= a[2] <= hi[2]:
            return None
        return next(k for k in range(3) if not lo[k] <= a[k] <= hi[k])

    def _step_refused(self, last, setpoint, t: int) -> bool:
        """A new setpoint further from the last applied one (or the held
        posture) than the loop can follow in the cycles since, whatever its
        source (at most MAX_STEP_CYCLES cycles' worth)."""
        b = self._step_bound
        if b is None:
            return False
        n = max(1, min(self._ref_age, MAX_STEP_CYCLES))
        a = setpoint.tolist() if isinstance(setpoint, np.ndarray) else list(setpoint)
        c = last.tolist()
        if abs(a[0] - c[0]) <= n * b[0] and abs(a[1] - c[1]) <= n * b[1] \
                and abs(a[2] - c[2]) <= n * b[2]:
            return False
        j = next(k for k in range(3) if not abs(a[k] - c[k]) <= n * b[k])
        self._refuse(last, Fault.SETPOINT_STEP,
                     f"joint {j + 1}: setpoint steps {abs(a[j] - c[j]):.4g} rad in {n} "
                     f"cycle{'s' if n > 1 else ''}, more than the loop can follow "
                     f"({n * self.follow.step[j]:.4g} rad in {n * self.period_ms} ms)", t)
        return True

    def _hold_reference(self, q) -> None:
        """The first new setpoint after a hold is judged from the held posture."""
        self._step_ref = np.array(q, dtype=float)
        self._ref_age = 0

    def _supervise(self, bits: IoBits, q, t: int) -> int:
        """The drive's supervision of one cycle: Fault bits still present."""
        present = 0
        latch = self.faults
        # servo power read back against the relays' last command
        commanded = self._written.get(A.SERVO_ENABLE_CARD0) == 1
        powered = bits.inputs["servo_power"]
        if commanded and not powered and not bits.fatal & _POWER_CUT_BY_CARD:
            latch.trip(Fault.SERVO_POWER, "servo power lost with the relays commanded closed", t)
        elif powered and not commanded and self._initialised:
            text = "servo power on with the relays commanded open; they are written open again"
            latch.trip(Fault.SERVO_POWER, text, t)
            self.messages.post(t, "status", text)
            self._written.pop(A.SERVO_ENABLE_CARD0, None)     # rewritten this cycle
            present |= int(Fault.SERVO_POWER)
        if q is None:
            return present
        a = q.tolist()
        # a homed joint outside the robot's range with the servos on: once per
        # excursion (re-enabled there, it may be driven back in)
        homed = self.angles.homed
        for j in range(3):
            if not (homed[j] and not self.hard_min[j] <= a[j] <= self.hard_max[j]):
                self._outside[j] = False
            elif self._servo_on and not self._outside[j]:
                self._outside[j] = True
                latch.trip(Fault.JOINT_RANGE, f"joint {j + 1} measured at {a[j]:.4f} rad, "
                           f"outside its range [{self.hard_min[j]:g}, {self.hard_max[j]:g}]", t)
        # the following error of the setpoint applied last cycle
        f = self._following
        if (f is not None and self._servo_on and self.step_guard
                and not getattr(self.law, "filters_setpoint", False)):
            s = self.setpoint.tolist()
            for j in range(3):
                if not abs(s[j] - a[j]) <= f[j]:
                    latch.trip(Fault.FOLLOWING_ERROR, f"joint {j + 1} is {abs(s[j] - a[j]):.4g} "
                               f"rad from its setpoint, more than the loop can explain "
                               f"({f[j]:.4g} rad)", t)
                    break
        return present

    def _check_period_ms(self, period_ms) -> int:
        lo, hi = period_bounds_ms(self.robot)
        if isinstance(period_ms, bool) or not isinstance(period_ms, (int, np.integer)) \
                or not lo <= period_ms <= hi:
            raise UserError(f"controller period {period_ms!r} ms: must be whole milliseconds in "
                            f"[{lo}, {hi}] (the watchdog allows "
                            f"{self.calibration.watchdog_full_scale_ms:g} ms per reload)")
        return int(period_ms)

    def _build_ops(self) -> None:
        self._read_ops = (
            [RegisterRead(A.STATUS_CARD0, 8), RegisterRead(A.STATUS_CARD1, 8),
             RegisterWrite(A.WATCHDOG_CARD0, 8, WATCHDOG_RELOAD),
             RegisterWrite(A.WATCHDOG_CARD1, 8, WATCHDOG_RELOAD),
             RegisterWrite(A.BINARY_INPUT_LATCH_CARD0, 8, 0)]
            + [RegisterRead(a, 8) for a in INPUT_BYTES]
            + [RegisterRead(A.ENCODER[j], 16) for j in range(3)]
        )
        self._read_ops_homing = self._read_ops + [RegisterRead(A.HOME_STATUS_CARD0, 8)]
        self._i_inputs = 5
        self._i_enc = 5 + len(INPUT_BYTES)
        self._drivers = tuple(A.SERVO_DRIVER[:3])
        self._bits_key = None
        self._bits = None
        self._outputs_key = None
        self._jumps = 0

    def request_parameters(self, parameters) -> None:
        """Change controller parameters task: new gains and period, validated
        now (UserError, nothing changes), effective from the next cycle."""
        p = self.law.validate(parameters)
        period_ms = getattr(p, "period", None)
        if period_ms is not None:
            ms = float(period_ms) * 1000.0
            if abs(ms - round(ms)) > 1e-9:
                raise UserError(f"controller period {period_ms} s is not whole milliseconds")
            self._check_period_ms(int(round(ms)))
        self._pending_params = p

    def request_switch(self, law: ControllerLaw) -> None:
        """Switch controller task: change the law; the arm holds its joint
        angles during the switch (see :mod:`controller.switch`)."""
        if not isinstance(law, ControllerLaw):
            raise UserError(f"{type(law).__name__} is not a controller law")
        if abs(law.period * 1000.0 - self.period_ms) > 1e-9:
            raise UserError(f"controller {law.name!r} has period {law.period * 1000.0:g} ms, "
                            f"the cycle runs at {self.period_ms} ms")
        self.switch.request(law)

    def set_gripper(self, closed: bool) -> None:
        """Pneumatic gripper line 1 (binary output), written next cycle."""
        self.gripper = bool(closed)

    @property
    def mode(self) -> Mode:
        return self.master.mode

    def next_transaction(self) -> list[RegisterOp] | None:
        """The op list the next :meth:`step` starts with: its read transaction
        (with the home status while homing), or None while the cards are not
        initialised (the step then writes first). A cycle's process image."""
        if not self._initialised:
            return None
        return self._read_ops_homing if self._want_home_status else self._read_ops

    def output_registers(self) -> list[tuple[int, int]]:
        """(addr, width) of every register the write transaction may write."""
        regs = [(a, 16) for a in self._drivers]
        regs += [(A.SERVO_ENABLE_CARD0, 8), (A.SERVO_ENABLE_CARD1, 8), (A.HOME_LATCH_CARD0, 8)]
        regs += [(a, 8) for a in encode_outputs(self._output_levels(servo_on=False))]
        return regs

    @property
    def jump_limit(self) -> int:
        return max_counts_per_cycle(self.robot, self.period_ms / 1000.0, self.jump_margin)

    # ---- the cycle ----

    def initialise(self, t_ms: int = 0) -> bool:
        """Hardware init of the master task: relays open, drivers 0, home
        latch disabled, outputs safe (brake on), watchdogs reloaded. A refused
        access latches a bus error fault and the init is retried next cycle."""
        ops = [RegisterWrite(A.WATCHDOG_CARD0, 8, WATCHDOG_RELOAD),
               RegisterWrite(A.WATCHDOG_CARD1, 8, WATCHDOG_RELOAD),
               RegisterWrite(A.SERVO_ENABLE_CARD0, 8, 0), RegisterWrite(A.SERVO_ENABLE_CARD1, 8, 0),
               RegisterWrite(A.HOME_LATCH_CARD0, 8, 0xF0)]
        ops += [RegisterWrite(A.SERVO_DRIVER[j], 16, 0) for j in range(3)]
        for a, v in encode_outputs(self._output_levels(servo_on=False)).items():
            ops.append(RegisterWrite(a, 8, v))
        results = self._transact(ops)
        bad = [r.error for r in results if r.error is not None]
        if bad:
            self.faults.trip(Fault.BUS_ERROR, f"hardware init: {bad[0]}", t_ms)
            return False
        self._written = {A.SERVO_ENABLE_CARD0: 0, A.HOME_LATCH_CARD0: 0xF0}
        self._written.update(encode_outputs(self._output_levels(servo_on=False)))
        self._initialised = True
        return True

    def _output_levels(self, servo_on: bool) -> dict[str, bool]:
        mode = self.master.mode
        return {
            "enable_controller": servo_on,
            "program_stop_lamp": mode in (Mode.FAULT, Mode.SERVO_OFF),
            "error_lamp": self.faults.active,
            "hour_meter": servo_on,
            "program_start_lamp": mode is Mode.WAIT_START,
            "brake": not servo_on,
            "gripper": self.gripper,
        }

    def step(self, now_ms: int) -> CycleResult:
        """One control cycle at virtual (or wall) time ``now_ms``."""
        t = int(now_ms)
        self._ref_age += 1          # cycles since the step rule's reference was set
        if not self._initialised:
            self.initialise(t)
        self._apply_pending()
        bits, raw, home_status, present = self._read(t)
        q = self._measure(raw, t)
        present |= self._supervise(bits, q, t)
        if q is None:
            q = self.q
        else:
            present |= self._jumps
        fault_bits = present | bits.fatal
        latch = self.faults
        if fault_bits:
            for f in _FATAL_FROM_IO:
                if bits.fatal & f:
                    latch.trip(f, self._detail(f, bits), t)
        if latch.acknowledge(bits.inputs["error_acknowledge"], (Fault(fault_bits),) if fault_bits else ()):
            self.messages.post(t, "status", "fault cleared by error acknowledge")

        # the master sequence
        m = self.master.step(MasterInput(t, bits, q, self.setpoint, home_status, latch.active,
                                         latch.describe() if latch.active else "",
                                         self.angles.homed))
        if m.failure:
            latch.trip(Fault.HOMING_FAILED, m.failure, t)
            self.messages.post(t, "homing", f"homing failed: {m.failure}")
        held = m.setpoint
        if m.zero is not None:
            shift = self._zero(m.zero[0], m.zero[1], t)
            q = self.angles.angles(self.encoder.counts)
            if held is not None:            # this cycle's hold, re-based with the angle
                held = held.copy()
                held[m.zero[0]] += shift
            # setpoints in flight were made in the old coordinates of that joint
            self.buffer.hold(q, drop_pending=True)
            self.buffer.outdate(t)
        self._followed = False
        self._want_home_status = m.want_home_status
        servo_on = m.servo_on and not latch.active

        # setpoint and law
        fresh = False
        if servo_on and (not self._servo_on or m.start_hold):
            self.law.reset(HoldState(q=q, servo_counts=None))
            self.buffer.hold(q, drop_pending=False)
            self._hold_reference(q)
        elif not servo_on:
            self._step_ref = None
        if servo_on and m.mode is Mode.RUNNING:
            setpoint, fresh = self._running_setpoint(q, held, t)
        else:
            setpoint = held if held is not None else (q if not servo_on else self.setpoint)
            if servo_on:
                self._hold_reference(setpoint)      # enabling, homing: the held posture
            if not servo_on and self.switch.pending is not None:
                self.law = self.switch.complete(self.law, None, q)
                self.messages.post(t, "dialogue", f"controller switched to {self.law.name}")
        counts = self.law.update(setpoint, q) if servo_on else _ZERO_COUNTS.copy()

        self._write(counts, servo_on, m.latch_enable, bool(fault_bits), t)
        if servo_on != self._servo_on:
            self.messages.post(t, "status", f"servo power {'on' if servo_on else 'off'}")
        self._servo_on = servo_on
        self.servo_counts = counts
        self.setpoint = np.asarray(setpoint, dtype=float)
        self.q = q
        self.cycles += 1
        result = CycleResult(t, q, self.setpoint, fresh, counts, servo_on,
                             int(self.faults.latched), m.mode, not self._followed)
        self.buffer.publish_state(result)
        return result

    def _transact(self, ops: list[RegisterOp]) -> list[RegisterResult]:
        """One exchange; accesses lost on the bus are sent again (only those,
        at most ``can_retries`` times). A retried status read comes after the
        watchdog reload of its transaction: an expiry it would have shown has
        already opened the card's relays (power off, brakes on)."""
        res = self.client.transact(ops)
        tries = 0
        while True:
            lost = [k for k, r in enumerate(res) if r.error is not None and r.error.timed_out]
            if not lost:
                return res
            self.lost_transactions += len(lost)
            if tries >= self.can_retries:
                return res
            tries += 1
            res = list(res)
            for k, r in zip(lost, self.client.transact([ops[k] for k in lost])):
                res[k] = r

    def _read(self, t: int):
        """The read transaction: (IoBits, encoder readings or None, home status
        or None, Fault bits of refused accesses)."""
        ops = self._read_ops_homing if self._want_home_status else self._read_ops
        res = self._transact(ops)
        present = 0
        raw_ok = True
        for r in res:
            if r.error is not None:
                bad = [i for i, x in enumerate(res) if x.error is not None]
                self.faults.trip(Fault.BUS_ERROR, str(res[bad[0]].error), t)
                present = int(Fault.BUS_ERROR)
                raw_ok = not any(self._i_enc <= i < self._i_enc + 3 for i in bad)
                break
        res = [0 if r.error is not None else r.value for r in res]
        key = tuple(res[:2]) + tuple(res[self._i_inputs:self._i_enc])
        if key != self._bits_key:
            self._bits_key = key
            self._bits = IoBits.decode(key[:2], dict(zip(INPUT_BYTES, key[2:])))
        raw = res[self._i_enc:self._i_enc + 3] if raw_ok else None
        home_status = res[-1] if self._want_home_status else None
        return self._bits, raw, home_status, present

    def _measure(self, raw, t: int):
        """Software encoder counts and joint angles from the counter readings
        (None: no angles this cycle). Sets self._jumps (Fault bits)."""
        self._jumps = 0
        if raw is None:
            return None
        if self.encoder is None:
            self.encoder = SoftwareEncoder(raw, self.jump_limit)
            if self._known_posture is not None:
                self.angles.set_posture(self._known_posture, self.encoder.counts)
        else:
            for j, d in self.encoder.update(raw):
                self.faults.trip(Fault.ENCODER_JUMP, f"joint {j + 1}: {d:+d} counts in one "
                                 f"cycle (limit {self.encoder.max_step})", t)
                self._jumps = int(Fault.ENCODER_JUMP)
                self._unhome_motor(j)
        return self.angles.angles(self.encoder.counts)

    def _write(self, counts, servo_on: bool, latch_enable: int, fault_now: bool, t: int) -> None:
        """The write transaction: servo drivers; relays, home latch and binary
        outputs only when they change (relays 0 again every cycle a fault is present)."""
        c = counts.tolist()
        ops = [RegisterWrite(self._drivers[0], 16, c[0]), RegisterWrite(self._drivers[1], 16, c[1]),
               RegisterWrite(self._drivers[2], 16, c[2])]
        written = self._written
        relay = 1 if servo_on else 0
        if written.get(A.SERVO_ENABLE_CARD0) != relay or (fault_now and not servo_on):
            ops += [RegisterWrite(A.SERVO_ENABLE_CARD0, 8, relay),
                    RegisterWrite(A.SERVO_ENABLE_CARD1, 8, relay)]
        latch = 0xF0 | (latch_enable & 0x0F)
        if written.get(A.HOME_LATCH_CARD0) != latch:
            ops.append(RegisterWrite(A.HOME_LATCH_CARD0, 8, latch))
        levels = self._output_levels(servo_on)
        key = tuple(levels.values())
        if key != self._outputs_key:
            for a, v in encode_outputs(levels).items():
                if written.get(a) != v:
                    ops.append(RegisterWrite(a, 8, v))
        wres = self._transact(ops)
        for op, r in zip(ops[3:], wres[3:]):
            if r.error is None:
                written[op.addr] = op.value
        self._outputs_key = key if all(r.error is None for r in wres[3:]) else None
        for r in wres:
            if r.error is not None:
                self.faults.trip(Fault.BUS_ERROR, str(r.error), t)

    def _running_setpoint(self, q, frozen, t):
        """Setpoint of a RUNNING cycle: buffer, program stop hold, or switch hold."""
        sw = self.switch
        if sw.pending is not None and not sw.holding:
            hold = sw.begin(q)
            self.buffer.hold(hold, drop_pending=True)
            self.messages.post(t, "dialogue", f"switching controller {self.law.name} -> "
                               f"{sw.pending.name}: holding the arm")
        if sw.holding:
            self._hold_reference(sw.q_hold)
            self.buffer.outdate(t)      # a planner's setpoint must know of the hold
            self.buffer.take()          # planner setpoints during the hold are not applied
            hold = sw.q_hold.copy()
            if sw.tick():
                self.law = sw.complete(self.law, self.servo_counts)
                self.messages.post(t, "dialogue", f"controller switched to {self.law.name}")
            return hold, False
        setpoint, fresh = self.buffer.take()
        if frozen is not None:
            self._hold_reference(frozen)
            self.buffer.outdate(t)
            return frozen, fresh
        self._followed = True
        ref = self._step_ref
        if not fresh:
            return setpoint, fresh
        j = self._outside_range(setpoint)
        last = ref if ref is not None else self.setpoint
        if j is not None:
            self._refuse(last, Fault.SETPOINT_RANGE,
                         f"joint {j + 1}: setpoint {float(setpoint[j]):.4g} rad is outside its "
                         f"range less the loop's margin [{self.follow.joint_min[j]:.4g}, "
                         f"{self.follow.joint_max[j]:.4g}] rad", t)
            return last.copy(), False
        if self.step_guard and not getattr(self.law, "filters_setpoint", False):
            if ref is not None and self._step_refused(ref, setpoint, t):
                return ref.copy(), False
        self._step_ref = setpoint
        self._ref_age = 0
        return setpoint, fresh

    def _apply_pending(self) -> None:
        p, self._pending_params = self._pending_params, None
        if p is None:
            return
        self.law.set_parameters(p)
        period = getattr(p, "period", None)
        if period is not None:
            self.period_ms = int(round(float(period) * 1000.0))
            self.master.period_s = self.period_ms / 1000.0
            self._set_follow_limits()
            if self.master._homing is not None:
                self.master._homing.period_s = self.master.period_s
            if self.encoder is not None:
                self.encoder.max_step = self.jump_limit

    def _zero(self, joint: int, pulse_q: float, t: int) -> float:
        """Homing found joint's reference pulse at angle pulse_q (cycle
        coordinates): zero its software count there and re-base the angle;
        returns the angle's shift."""
        j = joint
        counts = self.encoder.counts
        before = float(self.angles.angles(counts)[j])
        # the count now = the motion since the pulse (the other motors hold)
        old, new = counts[j], int(round((before - pulse_q) / self.angles.K[j, j]))
        self.encoder.set_count(j, new)
        self.angles.count_changed(j, old, new)      # every other angle stays continuous
        self.angles.set_home(j, float(self.calibration.home_q[j]),
                             [0 if m == j else counts[m] for m in range(3)])
        after = float(self.angles.angles(counts)[j])
        self.master.home_offset_changed(j, after - before)
        self.messages.post(t, "homing", f"joint {j + 1}: software encoder zeroed at "
                           f"home ({self.calibration.home_q[j]:+.4f} rad)")
        return after - before

    def _unhome_motor(self, motor: int) -> None:
        """An encoder jump on a motor invalidates every joint angle it enters."""
        K = self.angles.K
        for j in range(3):
            if K[j, motor] != 0.0:
                self.angles.homed[j] = False

    @staticmethod
    def _detail(f: Fault, bits: IoBits) -> str:
        if f is Fault.INTERFACE_FAILURE:
            return f"status bit 0 on card {bits.cards_with(A.STATUS_INTERFACE_FAILURE)}"
        if f is Fault.WATCHDOG:
            return f"status bit 3 on card {bits.cards_with(A.STATUS_WATCHDOG)}"
        return f"{f.label} input set"
