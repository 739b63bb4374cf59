"""The force sensor chain of CPU_0's force sensor server, as plain functions
and a small state object (no Zenoh, no tasks): the one place of the math.

Chain (software.md, io.md): RD_Start, the eight raw values of Force_Data,
RD_Stop; F = C raw with the units (forces * 44.48 -> N, torques * 1.1298 ->
N m), with the software's own calibration (controller/calibration.toml, not
the emulated board's figures); minus the bias (the mean of 50
readings, sensor frame); then the selected tool transform (one of five 4x4
transforms, identity after OPEN).

Tool transform: the 4x4 matrix [[R, p], [0, 1]] is the tool frame's pose in
the sensor frame; the wrench at the tool point in tool axes is
f_t = R^T f_s, m_t = R^T (m_s - p x f_s).

:class:`ForceArea` is the shared data area the LOOPREAD loop writes and the
impedance controller of CPU_2 reads (the newest sample wins).

>>> chain = ForceChain.for_robot("v15")
>>> chain.wrench([0] * 8).tolist()
[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from controller.calibration import Calibration, calibration
from hil_interface import addresses as A
from hil_interface.registers import RegisterRead
from v15base.errors import UserError

__all__ = ["BIAS_SAMPLES", "TOOLS", "ForceArea", "ForceChain", "ForceSample", "apply_tool",
           "check_transform", "read_raw", "start_conversion", "stop_conversion"]

TOOLS = 5            # tool transforms the server keeps
BIAS_SAMPLES = 50    # readings averaged into the bias


def apply_tool(wrench, T) -> np.ndarray:
    """The wrench (sensor frame) expressed at the tool point in tool axes.

    >>> T = np.eye(4); T[:3, 3] = [0.0, 0.0, 0.1]
    >>> apply_tool([1.0, 0.0, 0.0, 0.0, 0.0, 0.0], T).round(6).tolist()
    [1.0, 0.0, 0.0, 0.0, -0.1, 0.0]
    """
    w = np.asarray(wrench, float)
    T = np.asarray(T, float)
    R, p = T[:3, :3], T[:3, 3]
    f, m = w[:3], w[3:]
    return np.concatenate([R.T @ f, R.T @ (m - np.cross(p, f))])


def check_transform(matrix) -> np.ndarray:
    """A 4x4 homogeneous transform (rotation + translation) or a UserError."""
    try:
        T = np.array(matrix, dtype=float)
    except (TypeError, ValueError):
        raise UserError("TOOL matrix: not numeric") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise UserError(f"TOOL matrix: expected a finite 4x4 matrix, got shape {T.shape}")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-9):
        raise UserError(f"TOOL matrix: last row {T[3].tolist()} must be [0, 0, 0, 1]")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise UserError("TOOL matrix: the upper left 3x3 is not a rotation")
    return T


# ---- the board, through the register protocol ----

def _checked(results) -> list:
    """The values read; a failed access raises its BusError."""
    return [r.checked() for r in results]


def start_conversion(client) -> None:
    """Read AD_Start: the board converts the eight channels continuously."""
    _checked(client.transact([RegisterRead(A.AD_START, 16)]))


def stop_conversion(client) -> None:
    """Read AD_Stop."""
    _checked(client.transact([RegisterRead(A.AD_STOP, 16)]))


RAW_READ_OPS = ([RegisterRead(A.RD_START, 16)] + [RegisterRead(a, 16) for a in A.FORCE_DATA_WORDS]
                + [RegisterRead(A.RD_STOP, 16)])


def read_raw(client) -> list[int]:
    """The eight raw values (signed), taken under RD_Start / RD_Stop in one
    transaction (``RAW_READ_OPS``); a refused access raises its BusError."""
    res = _checked(client.transact(RAW_READ_OPS))
    return [v - 0x10000 if v & 0x8000 else v for v in res[1:9]]


# ---- calibration, bias, tool ----

class ForceChain:
    """Calibration, bias and tool transforms of the force sensor server.

    :param calibration: the software's calibration of the robot (matrix C,
        raw counts per unit, the units).
    """

    def __init__(self, calibration: Calibration) -> None:
        self.calibration = calibration
        self.reset()

    @classmethod
    def for_robot(cls, robot="v15") -> "ForceChain":
        return cls(calibration(robot))

    def reset(self) -> None:
        """What OPEN does: five identity tools, tool 0, zero bias."""
        self.tools = [np.eye(4) for _ in range(TOOLS)]
        self.tool = 0
        self.bias = np.zeros(6)

    def sensor_wrench(self, raw: Sequence[int]) -> np.ndarray:
        """C raw with the units (N, N m), sensor frame, before the bias."""
        r = np.asarray(raw, dtype=float)
        if r.shape != (8,):
            raise UserError(f"force data: expected 8 raw values, got {r.size}")
        return self.calibration.raw_to_wrench(r)

    def wrench(self, raw: Sequence[int]) -> np.ndarray:
        """The full chain: calibrated, unbiased, at the selected tool (N, N m)."""
        return apply_tool(self.sensor_wrench(raw) - self.bias, self.tools[self.tool])

    def set_bias(self, raws: Sequence[Sequence[int]]) -> np.ndarray:
        """The bias = mean calibrated wrench of the given readings."""
        if len(raws) == 0:
            raise UserError("BIAS: no readings to average")
        self.bias = np.mean([self.sensor_wrench(r) for r in raws], axis=0)
        return self.bias

    def zero_bias(self) -> None:
        self.bias = np.zeros(6)

    def _tool_number(self, k, request: str) -> int:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < TOOLS:
            raise UserError(f"{request} tool = {k!r}: a tool number 0-{TOOLS - 1}")
        return int(k)

    def set_tool(self, k: int, matrix) -> None:
        """TOOL: store a transform (checked) under tool number k."""
        k = self._tool_number(k, "TOOL")
        self.tools[k] = check_transform(matrix)

    def select(self, k: int) -> None:
        """SELECT: the tool applied to later readings."""
        self.tool = self._tool_number(k, "SELECT")


# ---- the shared data area ----

@dataclass(frozen=True)
class ForceSample:
    """One reading: time stamp (ms) and the wrench at the selected tool."""

    t_ms: int
    wrench: np.ndarray   # (6,) fx, fy, fz (N), tx, ty, tz (N m), tool axes


class ForceArea:
    """The newest force sample, written by the reading loop (any thread) and
    read by the controller without waiting.

    >>> area = ForceArea()
    >>> area.latest() is None
    True
    >>> area.put(10, [0, 0, 5.0, 0, 0, 0]); float(area.latest().wrench[2])
    5.0
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._sample: ForceSample | None = None
        self.samples = 0

    def put(self, t_ms: int, wrench) -> None:
        w = np.array(wrench, dtype=float).reshape(-1)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise UserError(f"force sample: expected 6 finite values, got {wrench!r}")
        s = ForceSample(int(t_ms), w)
        with self._lock:
            self._sample = s
            self.samples += 1

    def put_message(self, msg: dict) -> None:
        """A sample as CPU_0's server publishes it: {"t_ms", "wrench", ...}."""
        self.put(msg.get("t_ms", 0), msg.get("wrench"))

    def latest(self) -> ForceSample | None:
        with self._lock:
            return self._sample

    def clear(self) -> None:
        """Forget the newest sample (the device was opened again)."""
        with self._lock:
            self._sample = None
            self.samples = 0
