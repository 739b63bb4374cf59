"""``v15 export RECORDING --csv``: a recording as CSV files for spreadsheet
users, one file per topic (``<out>/<topic with / as _>.csv``): a row per
message, the columns ``t_s`` (the run's time stamp in seconds) and ``seq``,
then the message fields in their first appearance order; a list becomes one
column per element (``q_1``, ``q_2``, ``q_3``), a nested object one column
per key (``record.q_1`` ...). A truncated recording is exported up to its
last complete message, and said so. The channels the writer derives in
Foxglove's schemas (frame transforms, log) are not exported: they repeat
the plant truth and the events.
"""

from __future__ import annotations

import csv
from pathlib import Path

from station.recording.mcap_reader import Recording, read_recording
from v15base.errors import UserError

__all__ = ["export_csv", "flatten"]


def flatten(msg: dict, prefix: str = "") -> dict:
    """Nested lists and objects as flat columns.

    >>> flatten({"t_ms": 10, "q": [0.1, 0.2], "m": {"a": 1}, "mode": "running"})
    {'t_ms': 10, 'q_1': 0.1, 'q_2': 0.2, 'm.a': 1, 'mode': 'running'}
    """
    out = {}
    for k, v in msg.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, f"{name}."))
        elif isinstance(v, list):
            for i, x in enumerate(v):
                if isinstance(x, (dict, list)):
                    out.update(flatten({f"{k}_{i + 1}": x}, prefix))
                else:
                    out[f"{name}_{i + 1}"] = x
        else:
            out[name] = v
    return out


def export_csv(recording, out_dir=None) -> tuple[Recording, list[Path]]:
    """Write the CSV files; (the recording read, the files written)."""
    rec = recording if isinstance(recording, Recording) else read_recording(recording)
    out = Path(out_dir) if out_dir is not None else Path(rec.path).with_suffix("")
    out = out if out_dir is not None else out.parent / f"{out.name}_csv"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{out}: cannot create the export folder ({exc.strerror})") from None
    files = []
    stamped = {m.topic for m in rec.messages if m.t_ms is not None}
    for topic in rec.topics():
        if topic not in stamped:
            continue
        rows = []
        columns: dict[str, None] = {"t_s": None, "seq": None}
        for m in rec.messages:
            if m.topic != topic or m.t_ms is None:
                continue
            flat = {"t_s": m.t_ms / 1000.0, "seq": m.seq}
            flat.update({k: v for k, v in flatten(m.decoded()).items() if k not in ("seq",)})
            for k in flat:
                columns.setdefault(k, None)
            rows.append(flat)
        path = out / (topic.replace("/", "_") + ".csv")
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow(r)
        files.append(path)
    return rec, files
