"""The in-process runner: CPU_2's control cycle and the emulated I/O hardware in one
process, in virtual time - deterministic and much faster than real time.

Each period: hand the planner's setpoint for this cycle to the buffer, run one
control cycle (it talks to the emulator only through the register client),
record, then advance the emulator one period (the plant at its 1 kHz clock).
The timing convention is :mod:`station.direct_loop`'s.

Start-up: ``homing="run"`` runs the master sequence with the io.md homing
procedure (call :meth:`InProcessRunner.home`); ``homing="skip"`` tells the
controller that the arm stands at ``q_start`` (the emulator's start posture)
and zeroes the encoders there, so the first cycle already runs the law with
servo power on - the start the planner's closed-loop model assumes.

CycleRecord: what the controller saw and did (setpoint, q_measured,
servo_counts, stale_count, faults, mode) and, read from the plant for truth
only and named so, q_true, current (motor armature currents) and
energy_total.

>>> with InProcessRunner(homing="skip") as run:                 # doctest: +SKIP
...     rec = run.run(lambda t: run.q_start, duration_s=1.0)
...     rec.stale_count[-1]
0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from controller.control_cycle import ControlCycle
from controller.master import Message, Mode
from hil_interface.client import RegisterClient
from hil_interface.transports.inprocess import InProcessTransport
from io_emulator.hardware import HardwareEmulator
from plant_fmu.plant import SampledPlant
from robot_model.parameters import load_robot
from station.recorder import Recorder
from v15base.errors import UserError

__all__ = ["CycleRecord", "InProcessRunner", "TRUTH_COLUMNS"]

TRANSPORTS = ("inprocess", "virtual-can")
TRUTH_COLUMNS = ("q_true", "current", "energy_total")   # read from the plant, not measured
_COLUMNS = {
    "t": (),
    "setpoint": (3,),
    "fresh": ((), np.bool_),
    "q_measured": (3,),
    "servo_counts": ((3,), np.int64),
    "servo_on": ((), np.bool_),
    "stale_count": ((), np.int64),
    "faults": ((), np.int64),
    "mode": ((), np.int64),
    "q_true": (3,),
    "current": (3,),
    "energy_total": (),
}


@dataclass
class CycleRecord:
    """Time-stamped arrays of one run, one row per control cycle at t (s).

    ``q_true``, ``current`` and ``energy_total`` are plant truth values (not
    what the controller measured); ``energy_end`` is energy_total one period
    after the last row (the energy of the whole run).
    """

    t: np.ndarray
    setpoint: np.ndarray
    fresh: np.ndarray
    q_measured: np.ndarray
    servo_counts: np.ndarray
    servo_on: np.ndarray
    stale_count: np.ndarray
    faults: np.ndarray
    mode: np.ndarray
    q_true: np.ndarray
    current: np.ndarray
    energy_total: np.ndarray
    energy_end: float = 0.0
    t_end: float = 0.0          # s, one period after the last row (end of the run)
    stale_before: int = 0       # the controller's stale count before the first row
    messages: list[Message] = field(default_factory=list)
    fault_history: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in _COLUMNS}

    @property
    def energy(self) -> float:
        """Energy consumed over the run (J, plant truth)."""
        return float(self.energy_end - self.energy_total[0]) if len(self.t) else 0.0

    def summary(self) -> dict:
        err = self.setpoint - self.q_measured
        return {
            "cycles": int(len(self.t)),
            "duration_s": round(float(self.t_end - self.t[0]), 9) if len(self.t) else 0.0,
            "energy_J": self.energy,
            "max_abs_error_rad": np.abs(err).max(axis=0).tolist() if len(err) else [],
            "max_abs_servo_counts": np.abs(self.servo_counts).max(axis=0).tolist()
            if len(err) else [],
            "stale_cycles": int(self.stale_count[-1] - self.stale_before) if len(self.t) else 0,
            "faults": [f"{r.t_ms} ms: {r.fault.label} ({r.detail})" for r in self.fault_history],
        }


def _check_setpoints(setpoints, n_cycles: int | None) -> np.ndarray:
    try:
        sp = np.array(setpoints, dtype=float)
    except (TypeError, ValueError):
        raise UserError("setpoints: not a numeric array") from None
    if sp.ndim != 2 or sp.shape[1] != 3:
        raise UserError(f"setpoints: expected an (n, 3) array of joint angles, got shape {sp.shape}")
    if len(sp) == 0:
        raise UserError("setpoints: no rows")
    missing = np.isnan(sp)
    partial = missing.any(axis=1) & ~missing.all(axis=1)
    if partial.any():
        raise UserError(f"setpoints row {int(np.argmax(partial))}: some joints NaN, others not "
                        "(a row of NaN means 'no new setpoint this cycle')")
    if np.isinf(sp).any():
        raise UserError(f"setpoints row {int(np.argmax(np.isinf(sp).any(axis=1)))}: infinite")
    if n_cycles is not None and len(sp) < n_cycles:
        raise UserError(f"setpoints: {len(sp)} rows for {n_cycles} cycles")
    return sp


class InProcessRunner:
    """Controller + emulated hardware in virtual time.

    :param robot: robot of robots.toml.
    :param q_start: the plant's start posture (default: pick-and-place start).
    :param period_ms: controller period.
    :param transport: ``"inprocess"`` (direct calls) or ``"virtual-can"``
        (CAN frames on python-can's virtual bus, served in lockstep).
    :param homing: ``"skip"`` (start homed at q_start) or ``"run"``.
    :param law: a controller law (default PI).
    :param seed, faults: for the emulator.
    :param plant: a Plant to reuse (reset to q_start; not closed here).
    :param cycle_options: further ControlCycle keywords (homing speeds, ...).
    """

    def __init__(self, robot: str = "v15", q_start: Sequence[float] | None = None,
                 period_ms: int = 10, transport: str = "inprocess", homing: str = "skip",
                 law=None, seed: int = 0, faults=None, plant=None, **cycle_options) -> None:
        if transport not in TRANSPORTS:
            raise UserError(f"transport {transport!r}: expected one of {', '.join(TRANSPORTS)}")
        if homing not in ("skip", "run"):
            raise UserError(f"homing {homing!r}: expected 'skip' or 'run'")
        self.robot = load_robot(robot)
        if q_start is None:
            q_start = self.robot.postures["pick_place_start"]
        self.q_start = np.array(q_start, dtype=float)
        if self.q_start.shape != (3,) or not np.all(np.isfinite(self.q_start)):
            raise UserError(f"q_start {q_start!r}: expected 3 finite joint angles")
        self._own_plant = plant is None
        self._link = None
        self.emulator = None
        if plant is None:
            plant = SampledPlant(self.robot, q_start=self.q_start)
        else:
            plant.reset(q_start=self.q_start)
        self._plant = plant
        try:
            self.emulator = HardwareEmulator(robot, plant=plant, q_start=self.q_start, seed=seed,
                                             faults=faults)
            if transport == "inprocess":
                link = InProcessTransport(self.emulator)
            else:
                link = self._virtual_can()
            self.client = RegisterClient(link)
            if homing == "skip":
                # servo power and the law from the first cycle (the planner's model)
                cycle_options.setdefault("enable_settle_cycles", 0)
            self.cycle = ControlCycle(self.client, self.robot, law=law, period_ms=period_ms,
                                      known_posture=self.q_start if homing == "skip" else None,
                                      **cycle_options)
        except BaseException:
            self.close()
            raise
        self.homing = homing

    def _virtual_can(self):
        # deferred: python-can and Zenoh load only for the transport that uses them
        from station.virtual_link import VirtualCanLink

        self._link = VirtualCanLink(self.emulator, lockstep=True)
        return self._link.transport

    # ---- lifecycle ----

    def close(self) -> None:
        if self.emulator is not None:
            self.emulator.close()
        if self._own_plant:
            self._plant.close()
        if self._link is not None:
            self._link.close()
            self._link = None

    def __enter__(self) -> "InProcessRunner":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- running ----

    @property
    def time_ms(self) -> int:
        return self.emulator.time_ms

    @property
    def messages(self) -> list[Message]:
        return self.cycle.messages.log

    def home(self, max_s: float = 120.0) -> "CycleRecord":
        """Run the start-up and homing sequence until the controller runs
        (holding the last setpoint); a UserError if a fatal error stops it or
        it does not finish within max_s of virtual time."""
        rec = self._new_recorder()
        end = self.time_ms + int(max_s * 1000)
        while self.cycle.mode is not Mode.RUNNING:
            if self.cycle.faults.active:
                raise UserError(f"start-up stopped by a fatal error at {self.time_ms} ms: "
                                + "; ".join(f"{r.fault.label} ({r.detail})"
                                            for r in self.cycle.faults.history))
            if self.time_ms >= end:
                raise UserError(f"homing did not finish within {max_s} s of virtual time "
                                f"(mode {self.cycle.mode.value}; {self.cycle.faults.describe()})")
            self._one(None, rec)
        return self._finish(rec)

    def run(self, setpoints: np.ndarray | Callable[[float], Sequence[float]] | None = None,
            duration_s: float | None = None, *,
            on_cycle: Callable[["InProcessRunner", int], None] | None = None,
            on_sample: Callable[["InProcessRunner", int], None] | None = None,
            sample_offset_ms: int | None = None) -> "CycleRecord":
        """Run cycles: ``setpoints`` is an (n, 3) array at the controller period
        (row k for cycle k; a row of NaN: no new setpoint that cycle), a
        callable t -> q (t from the start of this run), or None (hold).
        ``duration_s`` defaults to the array's length. ``on_cycle(runner, k)``
        is called before cycle k (tests use it to act on the hardware);
        ``on_sample(runner, k)`` ``sample_offset_ms`` after cycle k's D/A
        write (default half a period: where CPU_0 samples in the four
        processes), the hardware advanced to that instant."""
        period = self.cycle.period_ms
        offset = period // 2 if sample_offset_ms is None else int(sample_offset_ms)
        if on_sample is not None and not 0 <= offset < period:
            raise UserError(f"sample_offset_ms = {sample_offset_ms}: expected 0..{period - 1}")
        n = None if duration_s is None else int(round(duration_s * 1000 / period))
        if n is not None and n < 0:
            raise UserError(f"duration_s = {duration_s} is negative")
        if setpoints is None or callable(setpoints):
            if n is None:
                raise UserError("duration_s is needed with a setpoint function or none")
            sp_array = None
        else:
            sp_array = _check_setpoints(setpoints, n)
            if n is None:
                n = len(sp_array)
        rec = self._new_recorder()
        t0 = self.time_ms
        if sp_array is not None:
            rows = list(sp_array[:n])
            missing = np.isnan(sp_array[:n, 0]).tolist()
        for k in range(n):
            if on_cycle is not None:
                on_cycle(self, k)
            if sp_array is not None:
                sp = None if missing[k] else rows[k]
            elif setpoints is not None:
                sp = setpoints((self.time_ms - t0) / 1000.0)
            else:
                sp = None
            self._one(sp, rec, None if on_sample is None else (on_sample, k, offset))
        return self._finish(rec)

    def stall(self, ms: int) -> None:
        """Advance the hardware without running the controller (a controller
        that hangs: the watchdog is not reloaded)."""
        self.emulator.advance(int(ms))

    def _new_recorder(self) -> Recorder:
        self._stale_before = self.cycle.buffer.stale_count
        return Recorder(_COLUMNS)

    def _one(self, setpoint, rec: Recorder, sample=None) -> None:
        cycle = self.cycle
        if setpoint is not None:
            cycle.buffer.put(setpoint)
        o = self._plant.outputs()         # truth at t_k, for the record only
        r = cycle.step(self.emulator.time_ms)
        rec.append(t=r.t_ms / 1000.0, setpoint=r.setpoint, fresh=r.fresh, q_measured=r.q,
                   servo_counts=r.servo_counts, servo_on=r.servo_on,
                   stale_count=cycle.buffer.stale_count, faults=r.faults, mode=r.mode.code,
                   q_true=o.q, current=o.current, energy_total=o.energy_total)
        if sample is None:
            self.emulator.advance(cycle.period_ms)
            return
        fn, k, offset = sample
        self.emulator.advance(offset)
        fn(self, k)
        self.emulator.advance(cycle.period_ms - offset)

    def _finish(self, rec: Recorder) -> CycleRecord:
        a = rec.arrays()
        return CycleRecord(**a, energy_end=float(self._plant.outputs().energy_total),
                         t_end=self.time_ms / 1000.0, stale_before=self._stale_before,
                         messages=list(self.cycle.messages.log),
                         fault_history=list(self.cycle.faults.history))
