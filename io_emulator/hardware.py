"""The hardware emulator: the two Reis I/O cards, the RTI-600 and the force
board around the plant FMU, stepped together in virtual time. It is the only
owner of the plant.

Data flow: servo driver registers -> FMU ``servo_voltage``; servo enable relays
AND no status fault -> ``servo_enable``; :meth:`HardwareEmulator.set_tool_force`
-> ``force_ext``; FMU outputs -> encoder counters, A/D channel voltages, home
bits, force-board raw values (from the FMU's ``tool_force``).

Stepping: :meth:`advance` steps the FMU in one call over each interval in
which nothing changes the plant's inputs, and splits the interval only where
something does (a watchdog expiry, a fault starting or ending). The FMU
integrates with a fixed 1 ms step, so one step over n ms is bit-identical to n
steps of 1 ms with the same inputs, and the plant inputs can only change at
those split points: the plant trajectory is the one of a 1 kHz loop. Register
values are derived from the plant state when they are read. Only what must be
observed between samples is stepped at the plant rate: while a home latch is
armed (the reference pulse is caught at the plant step in which the motor
passes it) and while an encoder misses counts.

>>> from hil_interface.addresses import SERVO_ENABLE_CARD0, WATCHDOG_CARD0
>>> with HardwareEmulator() as hw:
...     hw.write(WATCHDOG_CARD0, 8, 0xFF); hw.write(SERVO_ENABLE_CARD0, 8, 1)
...     hw.advance(10); hw.servo_powered
True
"""

from __future__ import annotations

import math
import threading
from typing import Iterable, Sequence

import numpy as np

from hil_interface import addresses as A
from hil_interface.binary_io import FEEDBACK_INPUTS, BinaryInputs, BinaryOutputs
from io_emulator.fault_injection import FaultSchedule, FaultSpec, parse_faults
from io_emulator.force_board import ForceBoard
from io_emulator.io_parameters import IoParameters, load_io
from io_emulator.register_map import Register, RegisterMap, Window
from io_emulator.reis_io_card import CardWiring, ReisIoCard
from io_emulator.rti600 import Rti600
from robot_model.parameters import Robot, load_robot
from plant_fmu.plant import FORCE_EXT_MAX_N as MAX_TOOL_FORCE_N, SampledPlant
from v15base.errors import UserError

__all__ = ["HardwareEmulator"]


def _rpy(r, p, y) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _rz(q) -> np.ndarray:
    c, s = math.cos(q), math.sin(q)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class HardwareEmulator:
    """The emulated I/O hardware of the V15 controller with its plant.

    :param robot: robot name of robots.toml (or a Robot); its ``io`` table is used.
    :param plant: a Plant to use (default: a new one; a given plant is not closed
        by :meth:`close`).
    :param q_start: initial joint angles (default: the pick-and-place start).
    :param seed: seeds the power-up encoder counts and all noise.
    :param faults: fault snippets applied at time 0 (see :mod:`io_emulator.fault_injection`).
    :param plant_rate_hz: the emulator's clock (a divisor of 1000 Hz).
    :param plant_overrides: FMU parameters for the plant it creates (e.g. the contact
        environment: ``surface_enabled``, ``surface_height``, ``hanging_mass``, ...).
    """

    def __init__(self, robot: str | Robot = "v15", plant=None, q_start: Sequence[float] | None = None,
                 seed: int = 0, faults=None, plant_rate_hz: int = 1000,
                 plant_overrides: dict | None = None) -> None:
        name = robot if isinstance(robot, str) else robot.name
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        if getattr(self.robot, "n_joints", 3) != 3:
            raise UserError(f"robot {name!r} is not a three-joint arm; the I/O emulator "
                            "needs one")
        self.io: IoParameters = load_io(name)
        if (isinstance(plant_rate_hz, bool) or not isinstance(plant_rate_hz, int)
                or plant_rate_hz <= 0 or 1000 % plant_rate_hz):
            raise UserError(f"plant_rate_hz = {plant_rate_hz!r}: must divide 1000 Hz "
                            "(1000, 500, 250, 200, 100, ...)")
        self.plant_rate_hz = plant_rate_hz
        self.step_ms = 1000 // plant_rate_hz
        self.lock = threading.RLock()
        self._own_plant = plant is None
        if plant is None:
            # its outputs read once per state: the A/D channels, the encoders and
            # the process's plant truth share one sample at each time
            plant = SampledPlant(self.robot, q_start=q_start, overrides=plant_overrides)
        elif plant_overrides:
            raise UserError("plant_overrides: give them to the Plant you pass in")
        self._plant = plant
        self._closed = False
        self.time_ms = 0
        self._cache = None

        ss = np.random.SeedSequence(int(seed))
        init_rng, adc_rng, force_rng, can_rng = (np.random.default_rng(s) for s in ss.spawn(4))
        self.adc_rng, self.can_rng = adc_rng, can_rng
        counts = [int(c) for c in init_rng.integers(0, 1 << 16, size=6)]

        T = np.asarray(self.robot.drives.motor_to_joint, dtype=float)
        home_q = np.asarray(self.io.home_q, dtype=float)
        self.home_motor = np.linalg.solve(T, home_q)
        self.home_edge_q = home_q + np.asarray(self.io.home_edge_offset_rev) * 2 * math.pi * np.abs(np.diag(T))
        home = [(k, float(self.home_edge_q[k]), float(self.home_motor[k])) for k in range(3)]

        self.faults = FaultSchedule()
        self.inputs = BinaryInputs()
        self.binary_outputs = BinaryOutputs()
        wiring = CardWiring(motor_angles=lambda: self._sample()[0],
                            joint_angles=lambda: self._sample()[1],
                            time_ms=lambda: self.time_ms, forced_inputs=self._forced_inputs,
                            faults=self.faults)
        io, step, ins, outs = self.io, self.step_ms, self.inputs, self.binary_outputs
        self.cards = (
            ReisIoCard(0, io, step, wiring, counts[:4], home + [None], ins, outs),
            ReisIoCard(1, io, step, wiring, counts[4:], [None, None], ins, outs),
        )
        self._tool_force = (0.0, 0.0, 0.0)
        self._hand = [0.0] * len(A.HAND_CONTROLLER)
        self._stuck: dict[int, float] = {}
        self.rti600 = Rti600(self._adc_voltage, self.io.rti600_busy_reads)
        self.force_board = ForceBoard(self.io, self._sensor_wrench, force_rng)
        kin = self.robot.kinematics
        self._joint_rot = [_rpy(*kin.joint_rpy[k]) for k in range(3)]

        self.map = RegisterMap(self._registers(), self._windows())
        if faults:
            self.apply_faults(faults)

    # ---- the register map ----

    def _registers(self) -> list[Register]:
        regs = self.cards[0].registers() + self.cards[1].registers()
        t = lambda: self.time_ms  # noqa: E731
        fb = self.force_board
        regs.append(Register(A.RTI600_BASE, 16, "w", "rti600_select",
                             lambda v: self.rti600.select(v, t(), A.RTI600_BASE),
                             "RTI-600 channel select / start conversion", checks_values=True))
        regs.append(Register(A.RTI600_BASE, 16, "r", "rti600_data",
                             lambda: self.rti600.read(t()), "RTI-600 busy (D15) / data"))
        for i, a in enumerate(A.FORCE_DATA_WORDS):
            regs.append(Register(a, 16, "r", f"force_data[{i}]",
                                 (lambda i: lambda: fb.data(i, t()))(i),
                                 f"force sensor raw gauge value {i}"))
        regs += [
            Register(A.AD_STOP, 16, "r", "ad_stop", lambda: fb.ad_stop(t()), "stop conversion"),
            Register(A.AD_START, 16, "r", "ad_start", lambda: fb.ad_start(t()), "start conversion"),
            Register(A.RD_START, 16, "r", "rd_start", lambda: fb.rd_start(t()),
                     "CPU takes Force_Data (board stops writing)"),
            Register(A.RD_STOP, 16, "r", "rd_stop", lambda: fb.rd_stop(t()),
                     "CPU releases Force_Data"),
        ]
        return regs

    @staticmethod
    def _windows() -> list[Window]:
        return [
            Window(A.ENCODER[0], 0x400, "Reis I/O cards"),
            Window(A.RTI600_BASE, A.RTI600_SIZE, "RTI-600"),
            Window(A.FORCE_BOARD_BASE, 0x100, "force sensor board"),
        ]

    def read(self, addr: int, width: int) -> int:
        """One bus read: the unsigned value, or :class:`BusError`."""
        return self.map.read(addr, width)

    def write(self, addr: int, width: int, value: int) -> None:
        """One bus write (value signed or unsigned of that width), or :class:`BusError`."""
        self.map.write(addr, width, value)

    # ---- plant samples ----

    @property
    def plant(self):
        """The Plant (for reading: energy, state for recording)."""
        return self._plant

    def _sample(self):
        """(motor_angle, q, motor_speed, current, tool_force) now, as lists."""
        c = self._cache
        if c is None:
            o = self._plant.outputs()
            c = self._cache = (o.motor_angle.tolist(), o.q.tolist(), o.motor_speed.tolist(),
                               o.current.tolist(), o.tool_force.tolist())
        return c

    def _adc_voltage(self, channel: int) -> float:
        return self._apply_adc_faults(channel, self._signal(channel))

    def _signal(self, channel: int) -> float:
        io = self.io
        if channel in A.CURRENT_MONITOR:
            k = A.CURRENT_MONITOR.index(channel)
            return self._sample()[3][k] / io.current_monitor_A_per_V
        if channel in A.TACHOMETER:
            k = A.TACHOMETER.index(channel)
            return self._sample()[2][k] * io.tach_V_per_rad_s
        if channel in A.HAND_CONTROLLER:
            return self._hand[A.HAND_CONTROLLER.index(channel)]
        return 0.0

    def _apply_adc_faults(self, channel: int, v: float) -> float:
        f = self.faults
        if not f.active:
            return v
        for s in f.of("adc_stuck"):
            if s.params["channel"] == channel:
                v = self._stuck[id(s)]
        for s in f.of("adc_offset"):
            if s.params["channel"] == channel:
                v += s.params["offset_V"]
        for s in f.of("adc_drift"):
            if s.params["channel"] == channel:
                v += s.params["rate_V_per_s"] * (self.time_ms - s.start_ms) / 1000.0
        for s in f.of("adc_noise"):
            if s.params["channel"] == channel:
                v += s.params["sigma_V"] * float(self.adc_rng.standard_normal())
        return v

    def _sensor_wrench(self) -> np.ndarray:
        """The wrench on the tool in the sensor's axes: the plant's total tool
        force (external force, contact, hanging mass), acting at the sensor's
        origin (so no torque)."""
        sample = self._sample()
        f = np.asarray(sample[4], dtype=float)
        if self.io.force_sensor_frame == "tool":
            q = sample[1]
            R = np.eye(3)
            for k in range(3):
                R = R @ self._joint_rot[k] @ _rz(q[k])
            f = R.T @ f
        return np.concatenate([f, np.zeros(3)])

    # ---- inputs of the world ----

    def set_input(self, name: str, level: bool) -> None:
        """Set a binary input's live level (latched into the input bytes by the
        software's latch write). The feedback inputs are the hardware's own."""
        if name in FEEDBACK_INPUTS:
            raise UserError(f"binary input {name!r} is the hardware's feedback (card 0's servo "
                            "power), not an input to set; a binary_input fault can hold it")
        self.inputs.set(name, level)

    def _forced_inputs(self) -> dict[str, bool]:
        """Inputs at a level the hardware sets: the servo power feedback contact
        (card 0's power at the latch), then what a binary_input fault holds."""
        forced = {"servo_power": self.cards[0].powered}
        forced.update((s.params["name"], s.params["value"]) for s in self.faults.of("binary_input"))
        return forced

    def set_tool_force(self, force: Sequence[float]) -> None:
        """External force on the tool point (N, base frame): the plant's
        ``force_ext`` from the next step; the force sensor measures it together
        with the plant's contact and hanging-mass forces."""
        try:
            f = tuple(float(x) for x in force)
        except (TypeError, ValueError):
            raise UserError(f"tool force: expected three finite numbers (N), got {force!r}") from None
        if len(f) != 3 or not all(math.isfinite(x) for x in f):
            raise UserError(f"tool force: expected three finite numbers (N), got {force!r}")
        if max(abs(x) for x in f) > MAX_TOOL_FORCE_N:
            raise UserError(f"tool force: {list(f)} N: a component beyond +-{MAX_TOOL_FORCE_N:g} N "
                            "(the plant's force_ext bound)")
        self._tool_force = f

    def set_hand_controller(self, volts: Sequence[float]) -> None:
        """Voltages of the hand controller's axes (on their RTI-600 channels)."""
        v = [float(x) for x in volts]
        if len(v) != len(self._hand) or not all(math.isfinite(x) for x in v):
            raise UserError(f"hand controller: expected {len(self._hand)} finite voltages")
        self._hand = v

    def outputs(self) -> dict[str, bool]:
        """The named binary outputs as last written."""
        return self.binary_outputs.named()

    @property
    def servo_powered(self) -> bool:
        """Card 0's amplifiers (joints 1-3) have power."""
        return self.cards[0].powered

    @property
    def brake_engaged(self) -> bool | None:
        """The plant's brakes hold (None once the emulator is closed)."""
        with self.lock:
            return None if self._closed else bool(self._plant.outputs().brake_engaged)

    # ---- faults ----

    def apply_faults(self, specs: Iterable) -> list[FaultSpec]:
        """Validate and schedule fault snippets (all or none); a fault without a
        start time starts now."""
        parsed = parse_faults(list(specs) if not isinstance(specs, (str, dict)) else specs)
        with self.lock:
            fixed = self.faults.add(parsed, self.time_ms)
            self._events()
        return fixed

    # ---- time ----

    def _next_event(self) -> int | None:
        t = self.time_ms
        times = [c.watchdog.next_event() for c in self.cards]
        times.append(self.faults.next_event(t) if self.faults.specs else None)
        times = [x for x in times if x is not None and x > t]
        return min(times) if times else None

    def _events(self) -> None:
        t = self.time_ms
        for card in self.cards:
            if card.watchdog.due(t):
                card.cut_power()
        if not self.faults.specs and not self.faults.active:
            return
        started, ended = self.faults.update(t)
        for s in started:
            if s.kind == "interface_failure":
                card = self.cards[s.params["card"]]
                card.interface_failure = True
                card.cut_power()
            elif s.kind == "adc_stuck":
                v = s.params["value_V"]
                self._stuck[id(s)] = self._signal(s.params["channel"]) if v is None else v
        for s in ended:
            self._stuck.pop(id(s), None)
        for c, card in enumerate(self.cards):
            card.interface_failure = any(s.params["card"] == c
                                         for s in self.faults.of("interface_failure"))
        noise = self.faults.of("force_noise")
        fb = self.force_board
        if noise:
            last = noise[-1].params
            fb.noise_N = last["sigma_N"]
            fb.noise_Nm = last["sigma_Nm"] if last["sigma_Nm"] is not None else self.io.force_noise_Nm
        else:
            fb.noise_N, fb.noise_Nm = self.io.force_noise_N, self.io.force_noise_Nm

    def _push_inputs(self) -> None:
        card = self.cards[0]
        self._plant.set_inputs(servo_voltage=card.driver_voltages(), servo_enable=card.powered,
                               force_ext=self._tool_force)

    def _needs_fine_steps(self) -> bool:
        return self.cards[0].home.armed or bool(self.faults.of("encoder_missing"))

    def advance(self, ms: int) -> None:
        """Run the plant and the cards ``ms`` milliseconds of virtual time."""
        if isinstance(ms, bool) or not isinstance(ms, int) or ms < 0:
            raise UserError(f"advance: {ms!r} is not a whole number of milliseconds >= 0")
        if ms % self.step_ms:
            raise UserError(f"advance: {ms} ms is not a multiple of the plant step "
                            f"({self.step_ms} ms at {self.plant_rate_hz} Hz)")
        if self._closed:
            raise UserError("advance: the emulator is closed")
        with self.lock:
            target = self.time_ms + ms
            self._events()
            while self.time_ms < target:
                nxt = target
                ev = self._next_event()
                if ev is not None and ev < nxt:
                    nxt = ev
                fine = self._needs_fine_steps()
                if fine:
                    nxt = min(nxt, self.time_ms + self.step_ms)
                    before = self._sample()[0]
                self._push_inputs()
                self._plant.step((nxt - self.time_ms) / 1000.0)
                self.time_ms = nxt
                self._cache = None
                if fine:
                    self._observe(before)
                self._events()

    def _observe(self, before: list[float]) -> None:
        after = self._sample()[0]
        card = self.cards[0]
        if card.home.armed:
            card.home.observe(before, after)
        for s in self.faults.of("encoder_missing"):
            j = s.params["joint"] - 1
            enc = card.encoders[j]
            enc.miss(s.params["fraction"] * (enc.counts(after[j]) - enc.counts(before[j])))

    # ---- the hardware's own safe stop ----

    def safe_stop(self, settle_ms: int = 5) -> dict:
        """Servo power off and the brakes on, by the hardware itself (its
        supervisor or controller is gone, or it is told to stop): both
        cards' relays open and stay open (``locked_out``: a controller still
        writing cannot close them again), the plant is advanced ``settle_ms``
        so that its outputs show it; the final state. Idempotent; a closed
        emulator reports what it last had."""
        with self.lock:
            for card in self.cards:
                card.cut_power()
                card.locked_out = True
            if not self._closed and settle_ms > 0:
                self.advance(int(settle_ms) // self.step_ms * self.step_ms or self.step_ms)
            o = self._plant.outputs() if not self._closed else None
            return {"t_ms": self.time_ms, "servo_powered": self.servo_powered,
                    "brake_engaged": self.brake_engaged,
                    "q": None if o is None else [float(x) for x in o.q],
                    "qd": None if o is None else [float(x) for x in o.qd]}

    # ---- lifecycle ----

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            if self._own_plant:
                self._plant.close()

    def __enter__(self) -> "HardwareEmulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def describe(self) -> list[dict]:
        """Every (address, width, direction) of the map, for docs and tools."""
        return [{"addr": r.address, "width": r.width, "direction": r.direction, "name": r.name,
                 "description": r.description} for r in self.map.registers]
