"""The data dump task of CPU_0 (force sensor, motor data): the workstation
asks for N points; the task collects N consecutive samples on board, then
sends them record by record (one reply each - the original network was too
slow to stream).

Request on ``cpu0/dump``: ``{"device": "force"|"motor"|"hand"|"rti600",
"n": N, "period_ms": P}``. The samples are the device's LOOPREAD samples: a
device whose loop is not running is opened if need be and looped at P ms
(default 10) for the dump, then put back as it was. Replies:
``{"ok": true, "device", "index": i, "n": N, "record": {...}}`` for i = 1..N,
or one ``{"ok": false, "error": ...}``.
"""

from __future__ import annotations

import threading

from v15base.errors import UserError

__all__ = ["DataDump", "MAX_POINTS"]

MAX_POINTS = 100_000


class DataDump:
    def __init__(self, devices: dict, timeout_per_sample_s: float = 1.0) -> None:
        self.devices = devices
        self.timeout_per_sample_s = timeout_per_sample_s

    def handle(self, msg: dict) -> list[dict]:
        name = msg.get("device")
        dev = self.devices.get(name)
        if dev is None:
            raise UserError(f"dump device {name!r}: expected one of {', '.join(self.devices)}")
        n = msg.get("n")
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_POINTS:
            raise UserError(f"dump n = {n!r}: a whole number of points in 1..{MAX_POINTS}")
        period = msg.get("period_ms", dev.loop_period_ms)
        if isinstance(period, bool) or not isinstance(period, int) or not 1 <= period <= 10000:
            raise UserError(f"dump period_ms = {period!r}: whole milliseconds in 1..10000")
        got: list[dict] = []
        full = threading.Event()

        def collect(rec: dict) -> None:
            if len(got) < n:
                got.append(rec)
                if len(got) == n:
                    full.set()

        was_open, was_looping = dev.is_open, dev.looping
        dev.listen(collect)
        try:
            if not was_open:
                dev.handle({"request": "OPEN"})
            if not was_looping:
                dev.start_loop(period)
            timeout = 5.0 + n * max(period / 1000.0, 0.001) * 4 + n * 0.01
            if not full.wait(timeout):
                raise UserError(f"dump: only {len(got)} of {n} samples within {timeout:.0f} s")
        finally:
            dev.unlisten(collect)
            if not was_looping:
                dev.stop_loop()
            if not was_open:
                dev.handle({"request": "CLOSE"})
        return [{"ok": True, "device": name, "index": i + 1, "n": n, "record": rec}
                for i, rec in enumerate(got)]
