"""The force/torque sensor and its VME A/D controller board.

Eight strain-gauge values, converted continuously (after a read of AD_Start)
at ``update_hz`` (about 1200 Hz for all eight), stored as signed 16-bit raw
values at Force_Data. A CPU reads RD_Start first (the board then stops writing
Force_Data), the eight values, then RD_Stop. AD_Stop stops conversion.

Raw values are consistent with the wrist wrench through the calibration matrix
C (6x8): F = C raw / counts_per_unit, forces in lb, torques in in-lb. The
emulator produces raw = round(pinv(C) w * counts_per_unit), the minimum-norm
gauge vector of the wrench w, so that C raw gives w back within quantisation.
Turning raw values into a wrench is the software's job, with its own
calibration (controller.calibration); the board only makes them. Noise
(Gaussian, per axis, in N and N m) is added to the wrench of each conversion
frame before it is turned into raw values.

Timing in virtual time: frame n of a conversion run completes at
``start + n / update_hz``; a read of Force_Data (not held by RD_Start) sees the
latest completed frame, computed from the wrist wrench at the latest plant
step (at most one plant step, 1 ms, older than the frame's own instant).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from io_emulator.io_parameters import IoParameters

__all__ = ["ForceBoard", "wrench_to_raw"]

RAW_MIN, RAW_MAX = -32768, 32767


def _units(io: IoParameters) -> np.ndarray:
    return np.array([io.force_lb_to_N] * 3 + [io.force_inlb_to_Nm] * 3)


def wrench_to_raw(wrench, io: IoParameters) -> np.ndarray:
    """Eight raw values (int64, clipped to 16 bits) of a wrench (N, N m).

    >>> from io_emulator.io_parameters import load_io
    >>> io = load_io("v15")
    >>> raw = wrench_to_raw([0.0, 0.0, 10.0, 0.0, 0.0, 0.0], io)
    >>> fz = io.force_calibration[2] @ raw / io.force_raw_counts_per_unit * io.force_lb_to_N
    >>> bool(abs(fz - 10.0) < 0.3)         # C raw: within quantisation
    True
    """
    w = np.asarray(wrench, dtype=float) / _units(io)
    gauges = _pinv(io) @ w
    return np.clip(np.rint(gauges * io.force_raw_counts_per_unit), RAW_MIN, RAW_MAX).astype(np.int64)


_PINV: dict[int, np.ndarray] = {}


def _pinv(io: IoParameters) -> np.ndarray:
    key = id(io.force_calibration)
    if key not in _PINV:
        _PINV[key] = np.linalg.pinv(io.force_calibration)
    return _PINV[key]


class ForceBoard:
    """Conversion and hand-over state of the board.

    :param wrench: () -> the true wrist wrench now (N, N m, sensor frame).
    :param rng: the noise generator (seeded by the emulator).
    """

    def __init__(self, io: IoParameters, wrench: Callable[[], np.ndarray],
                 rng: np.random.Generator) -> None:
        self.io = io
        self._wrench = wrench
        self._rng = rng
        self.noise_N = io.force_noise_N
        self.noise_Nm = io.force_noise_Nm
        self.converting = False
        self.held = False
        self.raw = [0] * 8
        self.frames = 0        # frames written to Force_Data so far
        self._start_ms = 0
        self._frame_index = 0  # index of the last frame written in this run

    def _completed(self, now_ms: int) -> int:
        return math.floor((now_ms - self._start_ms) * self.io.force_update_hz / 1000.0 + 1e-9)

    def _refresh(self, now_ms: int) -> None:
        if not self.converting or self.held:
            return
        n = self._completed(now_ms)
        if n > self._frame_index:
            self._frame_index = n
            self.frames += 1
            w = np.array(self._wrench(), dtype=float)
            if self.noise_N > 0 or self.noise_Nm > 0:
                sigma = np.array([self.noise_N] * 3 + [self.noise_Nm] * 3)
                w = w + self._rng.standard_normal(6) * sigma
            self.raw = [int(x) & 0xFFFF for x in wrench_to_raw(w, self.io)]

    def ad_start(self, now_ms: int) -> int:
        if not self.converting:
            self.converting = True
            self._start_ms = now_ms
            self._frame_index = 0
        return 0

    def ad_stop(self, now_ms: int) -> int:
        self._refresh(now_ms)
        self.converting = False
        return 0

    def rd_start(self, now_ms: int) -> int:
        self._refresh(now_ms)
        self.held = True
        return 0

    def rd_stop(self, now_ms: int) -> int:
        self.held = False
        if self.converting:
            # the frames completed while held were not written; the next one is
            self._frame_index = max(self._frame_index, self._completed(now_ms))
        return 0

    def data(self, i: int, now_ms: int) -> int:
        self._refresh(now_ms)
        return self.raw[i]
