"""CPU_1's client of the CPU_0 device servers: open a device for a planner
(OPEN, then LOOPREAD so its data are published every period) and close it
again (LOOPREAD off, CLOSE)."""

from __future__ import annotations

from controller.runtime.zenoh_layout import Layout, RequestFailed, request

__all__ = ["DeviceControl"]


class DeviceControl:
    def __init__(self, session, layout: Layout, period_ms: int, timeout_s: float = 5.0) -> None:
        self.session = session
        self.layout = layout
        self.period_ms = int(period_ms)
        self.timeout_s = float(timeout_s)

    def _ask(self, device: str, message: dict) -> dict:
        r = request(self.session, self.layout.device(device), message, self.timeout_s)
        if not r.get("ok"):
            raise RequestFailed(f"cpu0 {device} {message.get('request')}: {r.get('error')}")
        return r

    def open(self, device: str) -> None:
        self._ask(device, {"request": "OPEN"})
        self._ask(device, {"request": "LOOPREAD", "enable": True, "period_ms": self.period_ms})

    def close(self, device: str) -> None:
        self._ask(device, {"request": "LOOPREAD", "enable": False})
        self._ask(device, {"request": "CLOSE"})
