"""The upload task of CPU_1: the time-stamped setpoints sent and the state
the controller returned, kept in an upload area, and answered on request to
the workstation.

The area is bounded: the most recent ``CAPACITY`` records of each (12 000:
two minutes at the 100 Hz planner and controller periods, longer than any
planned trajectory), each kept as its compact JSON (about 120 bytes for a
setpoint, 400 for a state: the bytes as published or received, not encoded
again) and decoded only when asked for. CPU_1's memory
therefore stops growing after two minutes, at about 9 MB for the area
(tests/runs/test_upload_bound.py measures it).

Request ``{"what": "setpoints" | "state", "since_ms": t, "n": N}``: the
records with ``t_ms >= since_ms``, at most N (the most recent ones), sent as
replies of up to ``CHUNK`` records each ``{"ok", "what", "records": [...],
"part", "parts"}``.
"""

from __future__ import annotations

import collections
import threading

from runtime.zenoh_layout import decode, encode
from v15base.errors import UserError

__all__ = ["CAPACITY", "UploadArea"]

CHUNK = 500
CAPACITY = 12_000


class UploadArea:
    def __init__(self, capacity: int = CAPACITY) -> None:
        self._areas = {"setpoints": collections.deque(maxlen=capacity),
                       "state": collections.deque(maxlen=capacity)}
        self._lock = threading.Lock()

    def add(self, what: str, record: dict, payload: bytes | None = None) -> None:
        """Keep a record (its time stamp and its compact JSON: ``payload`` when
        the caller has it already, the message as published)."""
        item = (record.get("t_ms", 0), encode(record) if payload is None else payload)
        with self._lock:
            self._areas[what].append(item)

    def __len__(self) -> int:
        return sum(len(a) for a in self._areas.values())

    def records(self, what: str, since_ms: int = 0, n: int | None = None) -> list[dict]:
        if what not in self._areas:
            raise UserError(f"upload: what = {what!r}: expected 'setpoints' or 'state'")
        with self._lock:
            kept = [raw for t, raw in self._areas[what] if t >= since_ms]
        if n is not None:
            kept = kept[-int(n):] if n > 0 else []
        return [decode(raw) for raw in kept]

    def handle(self, msg: dict) -> list[dict]:
        what = msg.get("what", "setpoints")
        since = msg.get("since_ms", 0)
        n = msg.get("n")
        if isinstance(since, bool) or not isinstance(since, (int, float)):
            raise UserError(f"upload: since_ms = {since!r} is not a number")
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 0):
            raise UserError(f"upload: n = {n!r} is not a whole number >= 0")
        recs = self.records(what, since, n)
        parts = max(1, -(-len(recs) // CHUNK))
        return [{"ok": True, "what": what, "part": i + 1, "parts": parts,
                 "records": recs[i * CHUNK:(i + 1) * CHUNK]} for i in range(parts)]
