"""The force sensor server of CPU_0 (the six-axis wrist force/torque sensor
behind its A/D controller board).

Requests (``{"request": NAME, ...}``):

- OPEN: get the time stamp, allocate the shared data area, set the five tool
  transforms to identity, select tool 0, zero the bias, start conversion
  (read AD_Start), mark open;
- CLOSE: mark closed, read AD_Stop, free the area;
- FTSREAD: (open) read RD_Start, the 8 raw values, RD_Stop; F = C raw, then
  forces * 44.48 -> N and torques * 1.1298 -> N m (robots.toml), minus the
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

import numpy as np

from controller.force_sensor import apply_tool, check_transform  # the one force-sensor math

from controller.processes.cpu0.device import DeviceServer
from v15hil.errors import UserError

__all__ = ["ForceSensorServer", "apply_tool"]

TOOLS = 5
BIAS_SAMPLES = 50


def force_data_addresses() -> tuple[int, ...]:
    """The eight Force_Data words (io.md: eight short ints from 0xFFFFC000)."""
    from io_emulator import addresses as A

    words = getattr(A, "FORCE_DATA_WORDS", None)
    if words is None:
        base = A.FORCE_DATA if isinstance(A.FORCE_DATA, int) else A.FORCE_DATA[0]
        words = tuple(base + 2 * i for i in range(8))
    return tuple(words)


class ForceSensorServer(DeviceServer):
    name = "force"
    label = "force sensor"
    REQUESTS = ("OPEN", "CLOSE", "FTSREAD", "LOOPREAD", "BIAS", "TOOL", "SELECT")

    def __init__(self, node, client, loop_period_ms: int = 10) -> None:
        from io_emulator.io_parameters import load_io

        super().__init__(node, client, loop_period_ms)
        self.io = load_io(node.config.robot)
        self.tools = [np.eye(4) for _ in range(TOOLS)]
        self.tool = 0
        self.bias = np.zeros(6)

    def _tool_number(self, msg: dict, request: str) -> int:
        k = msg.get("tool")
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < TOOLS:
            raise UserError(f"{request} tool = {k!r}: a tool number 0-{TOOLS - 1}")
        return k

    def do_open(self, msg: dict) -> dict:
        from io_emulator import addresses as A

        out = super().do_open(msg)
        self.tools = [np.eye(4) for _ in range(TOOLS)]
        self.tool = 0
        self.bias = np.zeros(6)
        self._check(self.client.transact([("r", A.AD_START, 16)]))
        return out

    def do_close(self, msg: dict) -> dict:
        from io_emulator import addresses as A

        was_open = self.is_open
        out = super().do_close(msg)
        if was_open:
            self._check(self.client.transact([("r", A.AD_STOP, 16)]))
        return out

    @staticmethod
    def _check(results) -> list:
        from io_emulator.registers import BusError

        for r in results:
            if isinstance(r, BusError):
                raise r
        return results

    def _raw(self) -> list[int]:
        from io_emulator import addresses as A

        ops = ([("r", A.RD_START, 16)] + [("r", a, 16) for a in force_data_addresses()]
               + [("r", A.RD_STOP, 16)])
        res = self._check(self.client.transact(ops))
        return [v - 0x10000 if v & 0x8000 else v for v in res[1:9]]

    def _sensor_wrench(self, raw) -> np.ndarray:
        from io_emulator.force_board import raw_to_wrench

        return raw_to_wrench(raw, self.io)

    def read(self, msg: dict) -> dict:
        raw = self._raw()
        w = apply_tool(self._sensor_wrench(raw) - self.bias, self.tools[self.tool])
        return {"wrench": w.round(6), "raw": raw, "tool": self.tool}

    def do_ftsread(self, msg: dict) -> dict:
        self.require_open()
        return self.sample(msg)

    def do_bias(self, msg: dict) -> dict:
        self.require_open()
        zero = msg.get("zero", False)
        if not isinstance(zero, bool):
            raise UserError(f"BIAS zero = {zero!r}: expected true or false")
        if zero:
            self.bias = np.zeros(6)
        else:
            self.bias = np.mean([self._sensor_wrench(self._raw()) for _ in range(BIAS_SAMPLES)],
                                axis=0)
        return {"bias": self.bias.round(6), "samples": 0 if zero else BIAS_SAMPLES}

    def do_tool(self, msg: dict) -> dict:
        self.require_open()
        k = self._tool_number(msg, "TOOL")
        self.tools[k] = check_transform(msg.get("matrix"))
        return {"tool": k}

    def do_select(self, msg: dict) -> dict:
        self.require_open()
        self.tool = self._tool_number(msg, "SELECT")
        return {"tool": self.tool}
