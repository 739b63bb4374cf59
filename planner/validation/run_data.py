"""A run's recording as arrays: what the controller saw and did
(``cpu2/state``), the RTI-600 samples of CPU_0's motor state server
(``cpu0/motor/data``), the plant's truth (``hardware/plant``), the setpoints
sent (``cpu1/setpoint``) and every process's events. Both ways of executing a
setpoint file (the four processes, or the in-process engine, which writes
the same topics) are read by this one module.

A motor state sample carries the current (A) and motor speed (rad/s) the
server reconstructed from its 12-bit codes (the middle of each code's
interval, six decimals); the codes are recovered exactly from them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner.validation.measurement import ControllerCycles, MotorSamples, Scaling
from station.recording.mcap_reader import read_recording
from v15base.errors import UserError

__all__ = ["RunData", "load_run_data", "from_recording"]


@dataclass
class RunData:
    """Arrays of one recorded run (times in virtual ms)."""

    cycles: ControllerCycles
    setpoint: np.ndarray            # applied by each cycle
    fresh: np.ndarray
    stale: np.ndarray               # cumulative stale-setpoint count
    faults: np.ndarray              # latched fault bits
    mode: list[str]
    samples: MotorSamples
    plant: dict[str, np.ndarray]
    sent_t_ms: np.ndarray           # setpoints sent by CPU_1
    sent_row: np.ndarray            # their file row (0 if not the file planner)
    events: list[dict] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)
    recording: str = ""
    complete: bool = True
    seq_gaps: int = 0               # messages missing from the recorded streams

    def plant_energy(self, t_from_ms: float, t_to_ms: float) -> float | None:
        """The FMU's supply energy (energy_total) between two times, linearly
        interpolated between its samples (truth, for comparison)."""
        t, e = self.plant.get("t_ms"), self.plant.get("energy_J")
        if t is None or len(t) < 2:
            return None
        return float(np.interp(t_to_ms, t, e) - np.interp(t_from_ms, t, e))


def _array(msgs, key, shape_tail=(), dtype=float):
    if not msgs:
        return np.zeros((0,) + shape_tail, dtype=dtype)
    return np.asarray([m[key] if m.get(key) is not None else np.nan for m in msgs], dtype=dtype)


def _gaps(rec) -> int:
    """Messages missing from counted streams: gaps in each topic's seq."""
    by_topic: dict[str, list[int]] = {}
    for m in rec.messages:
        if m.seq:
            by_topic.setdefault(m.topic, []).append(m.seq)
    missing = 0
    for seqs in by_topic.values():
        s = sorted(set(seqs))
        missing += (s[-1] - s[0] + 1) - len(s)
    return missing


def from_recording(rec, robot: str = "v15") -> RunData:
    """The arrays of a read recording (station.recording.mcap_reader)."""
    scaling = Scaling.for_robot(robot)
    state = rec.of("cpu2/state")
    state.sort(key=lambda m: m["t_ms"])
    cycles = ControllerCycles(_array(state, "t_ms", dtype=np.int64),
                              np.asarray([m["q"] for m in state], float).reshape(-1, 3),
                              np.asarray([m["servo_counts"] for m in state], np.int64).reshape(-1, 3),
                              _array(state, "servo_on", dtype=bool))
    motor = rec.of("cpu0/motor/data")
    motor.sort(key=lambda m: m["t_ms"])
    cur = np.asarray([m["current_A"] for m in motor], float).reshape(-1, 3)
    spd = np.asarray([m["motor_speed_rad_s"] for m in motor], float).reshape(-1, 3)
    samples = MotorSamples(_array(motor, "t_ms", dtype=np.int64),
                           scaling.current_code(cur), scaling.speed_code(spd))
    plant_msgs = rec.of("hardware/plant")
    plant_msgs.sort(key=lambda m: m["t_ms"])
    plant = {"t_ms": _array(plant_msgs, "t_ms")}
    for key in ("q", "qd", "current", "motor_speed"):
        plant[key] = np.asarray([m[key] for m in plant_msgs], float).reshape(-1, 3)
    for key in ("energy_J",):
        plant[key] = _array(plant_msgs, key)
    for key in ("servo_powered", "brake_engaged", "overcurrent"):
        plant[key] = _array(plant_msgs, key, dtype=bool)
    sent = rec.of("cpu1/setpoint")
    sent.sort(key=lambda m: m["t_ms"])
    return RunData(
        cycles=cycles,
        setpoint=np.asarray([m["setpoint"] for m in state], float).reshape(-1, 3),
        fresh=_array(state, "fresh", dtype=bool),
        stale=_array(state, "stale", dtype=np.int64),
        faults=_array(state, "faults", dtype=np.int64),
        mode=[str(m.get("mode")) for m in state],
        samples=samples, plant=plant,
        sent_t_ms=_array(sent, "t_ms", dtype=np.int64),
        sent_row=np.asarray([m.get("row") or 0 for m in sent], np.int64),
        events=rec.of("/events"),
        metadata=dict(rec.metadata), recording=str(rec.path), complete=rec.complete,
        seq_gaps=_gaps(rec))


def load_run_data(path, robot: str = "v15") -> RunData:
    """Read a recording file into arrays (UserError if it is not one)."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: no such recording")
    return from_recording(read_recording(p), robot)
