"""The client of CPU_0's device servers that CPU_1 and CPU_2 share: open a
device for a planner or a controller law (OPEN, then LOOPREAD so that its
data are published every period), bias the force sensor, and close the
device again (LOOPREAD off, CLOSE)."""

from __future__ import annotations

from runtime.zenoh_layout import Layout, RequestFailed, request

__all__ = ["DeviceControl"]


class DeviceControl:
    """CPU_0 device requests over ``session``; a refused one raises
    :class:`~runtime.zenoh_layout.RequestFailed` naming the device
    and the request."""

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

    def bias(self, device: str) -> dict:
        """BIAS: the average of 50 readings becomes the zero (the force sensor)."""
        return self._ask(device, {"request": "BIAS", "zero": False})

    def close(self, device: str) -> None:
        self._ask(device, {"request": "LOOPREAD", "enable": False})
        self._ask(device, {"request": "CLOSE"})
