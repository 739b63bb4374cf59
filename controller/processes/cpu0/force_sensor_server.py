"""The force sensor server of CPU_0 (the six-axis wrist force/torque sensor
behind its A/D controller board).

Requests (``{"request": NAME, ...}``):

- OPEN: get the time stamp, allocate the shared data area, set the five tool
  transforms to identity, select tool 0, zero the bias, start conversion
  (read AD_Start), mark open;
- CLOSE: mark closed, read AD_Stop, free the area;
- FTSREAD: (open) read RD_Start, the 8 raw values, RD_Stop; F = C raw, then
  forces * 44.48 -> N and torques * 1.1298 -> N m (controller/calibration.toml), minus the
  bias, then the selected tool transform; store and signal new data. Reply
  ``{"t_ms", "wrench": [fx, fy, fz, tx, ty, tz], "raw": [8], "tool"}``;
- LOOPREAD ``{"enable": bool, "period_ms"}``: a loop task reading
  continuously into the shared area (and publishing each sample);
- BIAS ``{"zero": false}``: average 50 readings into the bias vector;
  ``{"zero": true}``: zero it (unbias);
- TOOL ``{"tool": 0-4, "matrix": 4x4}``: store a tool transform;
- SELECT ``{"tool": 0-4}``: the tool applied to later reads;
- anything else: ``{"ok": false, "error": "invalid request"}``.

Tool transform: the 4x4 matrix [[R, p], [0, 1]] is the tool frame's pose in
the sensor frame; the wrench at the tool point in tool axes is
f_t = R^T f_s, m_t = R^T (m_s - p x f_s).
"""

from __future__ import annotations

from controller.force_sensor import (BIAS_SAMPLES, RAW_READ_OPS, ForceChain, read_raw,
                                     start_conversion, stop_conversion)
from controller.processes.cpu0.device import DeviceServer
from v15base.errors import UserError

__all__ = ["ForceSensorServer"]


class ForceSensorServer(DeviceServer):
    """The requests above on the one force-sensor chain (controller/force_sensor.py)."""

    name = "force"
    label = "force sensor"
    REQUESTS = ("OPEN", "CLOSE", "FTSREAD", "LOOPREAD", "BIAS", "TOOL", "SELECT")

    def __init__(self, node, client, loop_period_ms: int = 10) -> None:
        super().__init__(node, client, loop_period_ms)
        self.chain = ForceChain(self.calibration)

    def do_open(self, msg: dict) -> dict:
        out = super().do_open(msg)
        self.chain.reset()
        start_conversion(self.client)
        return out

    def do_close(self, msg: dict) -> dict:
        was_open = self.is_open
        out = super().do_close(msg)
        if was_open:
            stop_conversion(self.client)
        return out

    def loop_transaction(self):
        return RAW_READ_OPS

    def read(self, msg: dict) -> dict:
        raw = read_raw(self.client)
        return {"wrench": self.chain.wrench(raw).round(6), "raw": raw, "tool": self.chain.tool}

    def do_ftsread(self, msg: dict) -> dict:
        self.require_open()
        return self.sample(msg)

    def do_bias(self, msg: dict) -> dict:
        self.require_open()
        zero = msg.get("zero", False)
        if not isinstance(zero, bool):
            raise UserError(f"BIAS zero = {zero!r}: expected true or false")
        if zero:
            self.chain.zero_bias()
        else:
            self.chain.set_bias([read_raw(self.client) for _ in range(BIAS_SAMPLES)])
        return {"bias": self.chain.bias.round(6), "samples": 0 if zero else BIAS_SAMPLES}

    def do_tool(self, msg: dict) -> dict:
        self.require_open()
        k = msg.get("tool")
        self.chain.set_tool(k, msg.get("matrix"))
        return {"tool": k}

    def do_select(self, msg: dict) -> dict:
        self.require_open()
        self.chain.select(msg.get("tool"))
        return {"tool": self.chain.tool}
