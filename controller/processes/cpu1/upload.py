"""The upload task of CPU_1: the time-stamped setpoints sent and the state
the controller returned, kept in an upload area (bounded: the most recent
``capacity`` of each), and answered on request to the workstation.

Request ``{"what": "setpoints" | "state", "since_ms": t, "n": N}``: the
records with ``t_ms >= since_ms``, at most N (the most recent ones), sent as
replies of up to ``CHUNK`` records each ``{"ok", "what", "records": [...],
"part", "parts"}``.
"""

from __future__ import annotations

import collections
import threading

from v15base.errors import UserError

__all__ = ["UploadArea"]

CHUNK = 500


class UploadArea:
    def __init__(self, capacity: int = 100_000) -> None:
        self._areas = {"setpoints": collections.deque(maxlen=capacity),
                       "state": collections.deque(maxlen=capacity)}
        self._lock = threading.Lock()

    def add(self, what: str, record: dict) -> None:
        with self._lock:
            self._areas[what].append(record)

    def __len__(self) -> int:
        return sum(len(a) for a in self._areas.values())

    def records(self, what: str, since_ms: int = 0, n: int | None = None) -> list[dict]:
        if what not in self._areas:
            raise UserError(f"upload: what = {what!r}: expected 'setpoints' or 'state'")
        with self._lock:
            out = [r for r in self._areas[what] if r.get("t_ms", 0) >= since_ms]
        return out if n is None else out[-int(n):] if n > 0 else []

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
