"""Execute a setpoint file on the emulated robot and record what happened.

Two engines, one recording format (the runtime's MCAP topics, read back by
:mod:`planner.validation.run_data`):

- ``processes`` (the default): the four processes of ``v15 run`` - hardware,
  CPU_0 (its motor state server samples the RTI-600 every
  ``sample_period_ms``), CPU_1 (the file planner replays the file), CPU_2
  (PI control) - in lockstep, or in soft real time with ``realtime``. The
  controller runs half a period after the planner (as in real time; in
  lockstep that is ``controller_phase_ms``), so every cycle applies the line
  sent just before it and line k reaches the controller at its cycle k, the
  timing the planner's closed-loop model assumes (docs/validation.md);
- ``inprocess``: the in-process runner (controller and emulated
  hardware in one process, the station's start: the enable cycles hold the
  first line, as the four processes' controller and the planner's model do),
  the RTI-600 sampled through the same registers half a period after every
  D/A write, where CPU_0 samples in the four processes: both engines measure
  a file alike, bit for bit. Fast and deterministic; the tests use it.

The energy window (:mod:`planner.move_end`): the file's span, (lines - 1)
periods, then the settling allowance holding its last line - the header's
``settle_s`` (what the planner counted), or the robot's
``move_end.settle_s`` for a file without one. Both engines run to its end.

The truth plant (:mod:`planner.validation.truth`) replaces the plant FMU's
parameters; the controller is always the nominal one.
"""

from __future__ import annotations

import datetime
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from controller.control_cycle import period_bounds_ms
from controller.master import ENABLE_SETTLE_CYCLES, Mode
from controller.processes.cpu1.file_planner import load_setpoint_file
from planner.move_end import header_allowance, window_cycles
from planner.validation.measurement import Scaling, read_motor_channels
from planner.validation.run_data import RunData, from_recording
from planner.validation.truth import Truth, load_truth
from plant_fmu.plant import Plant
from robot_model.parameters import load_robot
from runtime.run_config import Ports, RunConfig
from runtime.zenoh_layout import encode
from station.in_process import InProcessRunner
from station.recording.mcap_reader import read_recording
from station.recording.mcap_writer import RecordingWriter
from station.run import start_on_free_ports
from v15base.errors import UserError
from v15base.toml_fields import is_whole

__all__ = ["ENGINES", "Execution", "execute", "load_setpoints"]

ENGINES = ("processes", "inprocess")
PREFIX = "v15"


@dataclass
class Execution:
    """One execution of a setpoint file: its recording as arrays, and the
    window of virtual time in which the file's lines were applied."""

    path: str
    setpoints: object               # controller.setpoint_file.SetpointFile
    truth: Truth
    engine: str
    mode: str
    data: RunData
    t_from_ms: int                  # the cycle that applied line 1
    t_to_ms: int                    # t_from + the window: (lines - 1) periods and the settling
    summary: dict
    wall_s: float
    settle_s: float = 0.0           # the settling allowance after the file's span
    settle_from: str = "header"     # where it came from: "header" or "robot"

    @property
    def period_ms(self) -> int:
        return int(round(self.setpoints.period * 1000.0))

    @property
    def recording(self) -> str:
        return self.data.recording


def load_setpoints(path, robot: str = "v15"):
    """The checked setpoint file (UserError naming the file and line) and
    its period in whole milliseconds."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: no such setpoint file")
    if p.is_dir():
        raise UserError(f"{p}: is a folder, not a setpoint file")
    sp, period_ms = load_setpoint_file(p, robot)

    lo, hi = period_bounds_ms(robot)
    if not lo <= period_ms <= hi:
        raise UserError(f"{p}: header: period_s = {sp.period:g} s: validate runs the controller "
                        f"at the file's period, which must be {lo}..{hi} ms")
    return sp, period_ms


def default_record_path(path, engine: str) -> Path:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("recordings") / f"validate-{Path(path).stem}-{stamp}"
    out, n = base.with_suffix(".mcap"), 1
    while out.exists():
        n += 1
        out = Path(f"{base}-{n}.mcap")
    return out


def execute(path, truth: str | Truth = "nominal", *, engine: str = "processes",
            realtime: bool = False, record=None, overwrite: bool = False,
            sample_period_ms: int = 10, seed: int = 0, faults=None,
            sample_offset_ms: int | None = None,
            progress: Callable[[str], None] | None = None) -> Execution:
    """Run the setpoint file ``path`` on the emulated robot (see the module
    text); the file and the truth are checked before anything moves.
    ``sample_offset_ms`` (in-process engine): the RTI-600 sample's instant
    after each D/A write - None for half a period (CPU_0's phase in the four
    processes), 0 for the instant of the write, before it (the end of the
    previous held period: identification's samples)."""
    if engine not in ENGINES:
        raise UserError(f"engine {engine!r}: expected one of {', '.join(ENGINES)}")
    if not is_whole(sample_period_ms, 1, 1000):
        raise UserError(f"sample period {sample_period_ms!r} ms: whole milliseconds in 1..1000")
    sp, period_ms = load_setpoints(path)
    truth = truth if isinstance(truth, Truth) else load_truth(truth)
    record = Path(record) if record is not None else default_record_path(path, engine)
    if record.exists() and not overwrite:
        raise UserError(f"{record}: a recording of that name exists (nothing recorded is "
                        "overwritten; choose another name)")
    settle_s, settle_from = header_allowance(sp.header, load_robot("v15"), str(path))
    cycles = window_cycles(len(sp.t), settle_s, sp.period, f"{path}: header: settle_s")
    t0 = time.perf_counter()
    if engine == "processes":
        if sample_offset_ms not in (None, period_ms // 2):
            raise UserError(f"the four processes sample half a period after the D/A write "
                            f"({period_ms // 2} ms), not {sample_offset_ms!r} ms")
        summary = _run_processes(path, sp, period_ms, cycles, truth, realtime, record,
                                 sample_period_ms, seed, faults, progress)
        mode = "realtime" if realtime else "lockstep"
    else:
        if realtime:
            raise UserError("the in-process engine runs in lockstep only (use the processes "
                            "engine for --realtime)")
        if sample_period_ms != period_ms:
            raise UserError(f"the in-process engine samples once per controller cycle "
                            f"({period_ms} ms), not every {sample_period_ms} ms")
        offset = period_ms // 2 if sample_offset_ms is None else sample_offset_ms
        if not is_whole(offset, 0, period_ms - 1):
            raise UserError(f"sample offset {sample_offset_ms!r} ms: whole milliseconds in "
                            f"0..{period_ms - 1}")
        summary = _run_inprocess(sp, period_ms, cycles, truth, record, seed, faults, progress,
                                 int(offset))
        mode = "lockstep"

    data = from_recording(read_recording(record))
    if not len(data.cycles.t_ms):
        raise UserError(f"{record}: the run recorded no control cycle")
    # the file spans (lines - 1) periods: its last line is the final state, held
    # for the settling allowance (the planner's closed-loop model runs the same cycles)
    t_from = int(data.cycles.t_ms[0])
    return Execution(str(path), sp, truth, engine, mode, data, t_from,
                     t_from + cycles * period_ms, summary, time.perf_counter() - t0,
                     settle_s, settle_from)


# ---------------------------------------------------------------- the four processes


def _run_processes(path, sp, period_ms, cycles, truth, realtime, record, sample_ms, seed,
                   faults, progress) -> dict:
    # to the end of the window and three cycles more (its last samples)
    duration_s = round(((cycles + 3) * period_ms + period_ms // 2) / 1000.0, 3)
    cfg = RunConfig(ports=Ports.free(), mode="realtime" if realtime else "lockstep",
                    prefix=PREFIX, robot="v15", seed=int(seed), planner="file",
                    setpoints=str(path), duration_s=duration_s, controller_period_ms=period_ms,
                    controller_phase_ms=period_ms // 2, loopread=("motor",),
                    loop_period_ms=int(sample_ms), plant_publish_ms=int(sample_ms),
                    faults=list(faults or []),
                    plant_overrides=dict(truth.overrides))
    duration = cfg.duration_s

    def show(r) -> None:
        if progress is not None:
            progress(f"t = {r.t_ms / 1000.0:6.2f} / {duration:g} s")

    run = start_on_free_ports(cfg, record, overwrite=True)
    try:
        run.wait(progress=show if progress is not None else None, interval_s=1.0)
        summary = run.stop()
    finally:
        run.close()
    bad = {k: v for k, v in summary.get("exit_codes", {}).items() if v not in (0, None)}
    if bad:
        raise UserError("the run's processes did not end cleanly: "
                        + ", ".join(f"{k} exit code {v}" for k, v in sorted(bad.items()))
                        + f" (recording kept: {record})")
    return summary


# ---------------------------------------------------------------- in one process


def _run_inprocess(sp, period_ms, cycles, truth, record, seed, faults, progress,
                   offset_ms: int) -> dict:
    scaling = Scaling.for_robot("v15")
    modes = list(Mode)
    lines = np.asarray(sp.q, float)
    # the file's lines, then its last one held to the window's end (and one cycle more)
    q = np.vstack([lines] + [lines[-1:]] * max(0, cycles + 1 - len(lines)))
    plant = Plant(truth.robot, q_start=q[0])
    topics = {k: f"{PREFIX}/{k}" for k in ("cpu2/state", "cpu0/motor/data", "hardware/plant",
                                           "cpu1/setpoint")}
    seq = dict.fromkeys(topics, 0)
    settings = {"engine": "inprocess", "robot": "v15", "truth": truth.name,
                "truth_overrides": truth.overrides,
                "setpoints": str(sp.header.get("created_by", "")), "period_ms": period_ms,
                "seed": seed, "faults": list(faults or [])}
    writer = RecordingWriter(record, {"settings": settings}, overwrite=True)
    held: list[tuple] = []      # written at the end in time-stamp order (the state comes last)

    def put(topic: str, msg: dict) -> None:
        seq[topic] += 1
        msg["seq"] = seq[topic]
        held.append((msg["t_ms"], len(held), topics[topic], msg["seq"], encode(msg)))

    def plant_record(run, t_ms: int) -> None:
        o = plant.outputs()
        put("hardware/plant", {"t_ms": t_ms, "q": o.q, "qd": o.qd, "motor_speed": o.motor_speed,
                               "current": o.current, "energy_J": o.energy_total,
                               "servo_powered": run.emulator.servo_powered,
                               "brake_engaged": o.brake_engaged, "overcurrent": o.overcurrent})

    def sample(run, k: int) -> None:
        t = run.time_ms
        cur, tach = read_motor_channels(run.client, scaling)
        put("cpu0/motor/data", {"t_ms": t,
                                "current_A": np.round(scaling.current(cur), 6),
                                "motor_speed_rad_s": np.round(scaling.speed(tach), 6)})
        if offset_ms:
            plant_record(run, t)        # the plant's truth at the sample's instant too

    def on_cycle(run, k: int) -> None:
        t = run.time_ms
        if not offset_ms:
            sample(run, k)              # at the write's instant, before it
        plant_record(run, t)
        put("cpu1/setpoint", {"t_ms": t, "q": q[k], "row": min(k + 1, len(lines)),
                              "planner": "file"})
        if progress is not None and k % 500 == 0:
            progress(f"t = {t / 1000.0:6.2f} / {len(q) * period_ms / 1000.0:g} s")

    summary = {}
    try:
        # the station's start: the enable cycles hold the posture, as the
        # four processes' controller does (and the planner's model)
        with InProcessRunner(robot="v15", q_start=q[0], period_ms=period_ms, plant=plant,
                             seed=seed, faults=faults,
                             enable_settle_cycles=ENABLE_SETTLE_CYCLES) as run:
            rec = run.run(q, on_cycle=on_cycle, on_sample=sample if offset_ms else None,
                          sample_offset_ms=offset_ms or None)
            plant_record(run, run.time_ms)
            for k in range(len(rec.t)):
                put("cpu2/state", {"t_ms": int(round(rec.t[k] * 1000)), "cycle": k + 1,
                                   "q": rec.q_measured[k], "setpoint": rec.setpoint[k],
                                   "fresh": bool(rec.fresh[k]), "servo_counts": rec.servo_counts[k],
                                   "servo_on": bool(rec.servo_on[k]), "faults": int(rec.faults[k]),
                                   "mode": modes[int(rec.mode[k])].value,
                                   "stale": int(rec.stale_count[k])})
            summary = rec.summary()
            summary["energy_J"] = rec.energy
    finally:
        plant.close()
        for t_ms, _, topic, n, data in sorted(held):
            writer.write(topic, t_ms, n, data)
        writer.close(summary)
    return summary
