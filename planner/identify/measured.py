"""What a run's recording holds of the controller side, and nothing else:
CPU_0's RTI-600 samples (current monitors, divided tachometers, already
reconstructed to the middle of each 12-bit code's interval) and CPU_2's
cycles (the joint angles its encoders measured, servo power, the counts it
wrote), with their time stamps. The plant's own topic (``hardware/plant``)
and the run's truth are never read here: the fit sees what the real robot's
controller could see. Of the run's metadata only what says whether the
recording can be fitted is read: that the run closed its recording with its
summary (a truncated or killed run's file has none), that it did not fault,
and the controller's robot (``settings.robot``). :func:`distinct` refuses the
same run given twice (its samples would count twice and shrink the standard
errors).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from station.recording.mcap_reader import read_recording
from v15base.errors import UserError

__all__ = ["MEASURED_TOPICS", "Measured", "distinct", "read_measured"]

MEASURED_TOPICS = ("cpu0/motor/data", "cpu2/state")


@dataclass
class Measured:
    """One run, at the RTI-600's sample times (s)."""

    name: str
    t: np.ndarray          # (n,) s
    q: np.ndarray          # (n, 3) joint angles from the encoders, at the sample times
    current: np.ndarray    # (n, 3) A, current monitors
    omega: np.ndarray      # (n, 3) rad/s motor speed, tachometers
    servo_on: np.ndarray   # (n,) servo power commanded by the last cycle
    source: str = ""
    counts: np.ndarray | None = None   # (n, 3) servo driver counts the last cycle wrote

    def __len__(self) -> int:
        return len(self.t)

    def fingerprint(self) -> str:
        """A digest of the samples themselves (the same run in two files, or
        copied under another name, has the same one)."""
        h = hashlib.sha256()
        for a in (self.t, self.q, self.current, self.omega, self.servo_on):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()


def distinct(runs) -> None:
    """UserError naming both files when two runs hold the same samples."""
    seen: dict[str, str] = {}
    for run in runs:
        key = run.fingerprint()
        if key in seen:
            raise UserError(f"{run.source}: the same run as {seen[key]} (the same samples); "
                            "a run given twice would count twice and shrink the standard errors")
        seen[key] = run.source


def _fittable(p: Path, rec, robot: str) -> None:
    """The recording is a whole run of ``robot``'s controller that did not fault."""
    if not rec.complete or "summary" not in rec.metadata:
        why = rec.truncation.reason if rec.truncation is not None else "no summary"
        raise UserError(f"{p}: truncated ({why}; complete up to t = "
                        f"{(rec.end_t_ms or 0) / 1000.0:.3f} s): only a run that closed its "
                        "recording with its summary is fitted")
    settings = rec.metadata.get("run", {}).get("settings", {})
    theirs = settings.get("robot") if isinstance(settings, dict) else None
    if theirs != robot:
        what = "names no robot" if theirs is None else f"is of robot {theirs!r}"
        raise UserError(f"{p}: the recording {what} (run.settings.robot); this fit is of "
                        f"robot {robot!r}")
    faults = rec.metadata["summary"].get("faults") or []
    if faults:
        raise UserError(f"{p}: the run faulted ({faults[0]}): its motion is not the servo's")


def _topic(rec, suffix: str) -> list[dict]:
    msgs = [m.decoded() for m in rec.messages if m.topic.endswith(suffix)]
    msgs.sort(key=lambda m: m["t_ms"])
    return msgs


def read_measured(path, name: str | None = None, robot: str = "v15") -> Measured:
    """The controller-side channels of a recording of ``robot``'s controller
    (UserError naming the file if it has none, or is not a whole run of
    that robot, see the module text)."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: no such recording")
    if p.is_dir():
        raise UserError(f"{p}: is a folder, not a recording")
    rec = read_recording(p)
    _fittable(p, rec, robot)
    motor = _topic(rec, MEASURED_TOPICS[0])
    state = _topic(rec, MEASURED_TOPICS[1])
    if len(motor) < 10:
        raise UserError(f"{p}: {len(motor)} RTI-600 motor samples (topic cpu0/motor/data); "
                        "too few to fit")
    if len(state) < 10:
        raise UserError(f"{p}: {len(state)} control cycles (topic cpu2/state); too few to fit")
    try:
        ts = np.asarray([m["t_ms"] for m in motor], float)
        cur = np.asarray([m["current_A"] for m in motor], float).reshape(-1, 3)
        spd = np.asarray([m["motor_speed_rad_s"] for m in motor], float).reshape(-1, 3)
        tc = np.asarray([m["t_ms"] for m in state], float)
        qc = np.asarray([m["q"] for m in state], float).reshape(-1, 3)
        on = np.asarray([bool(m.get("servo_on")) for m in state])
        counts = np.asarray([m["servo_counts"] for m in state], float).reshape(-1, 3)
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{p}: a motor sample or control cycle lacks a field ({exc})") from None
    # samples inside the cycles' span; joint angles and servo power at the sample times
    keep = (ts >= tc[0]) & (ts <= tc[-1])
    ts, cur, spd = ts[keep], cur[keep], spd[keep]
    q = np.column_stack([np.interp(ts, tc, qc[:, j]) for j in range(3)])
    last = np.clip(np.searchsorted(tc, ts, side="left") - 1, 0, len(tc) - 1)
    return Measured(name or p.stem, ts / 1000.0, q, cur, spd, on[last], str(p), counts[last])
