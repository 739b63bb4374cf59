"""The emulated I/O hardware's figures of a robot, read from its
``[robots.NAME.io]`` table of robot_model/robots.toml (the one home of every
robot parameter): the D/A, encoder, watchdog, homing and A/D scalings and the
force sensor's calibration the cards are built with. The control software has
its own figures (controller/calibration.toml); the manual both share
(addresses, bit layouts, the RTI-600 wiring) is hil_interface.addresses.

>>> io = load_io("v15")
>>> io.K_DAC, io.encoder_counts_per_rev
(0.0049, 4000)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from robot_model.parameters import ParameterError, robot_section

__all__ = ["IoParameters", "load_io"]

SENSOR_FRAMES = ("tool", "base")


@dataclass(frozen=True)
class IoParameters:
    """Scalings and choices of the emulated I/O hardware."""

    robot: str
    K_DAC: float
    dac_bits: int
    encoder_counts_per_rev: int
    watchdog_full_scale_ms: float
    home_q: tuple[float, float, float]
    home_edge_offset_rev: tuple[float, float, float]
    current_monitor_A_per_V: float
    tach_V_per_krpm: float
    tach_divider: float
    rti600_conversion_us: float
    rti600_busy_reads: int
    force_update_hz: float
    force_raw_counts_per_unit: float
    force_sensor_frame: str
    force_noise_N: float
    force_noise_Nm: float
    force_lb_to_N: float
    force_inlb_to_Nm: float
    force_calibration: np.ndarray  # (6, 8)

    @property
    def dac_min(self) -> int:
        return -(1 << (self.dac_bits - 1))

    @property
    def dac_max(self) -> int:
        return (1 << (self.dac_bits - 1)) - 1

    @property
    def counts_per_rad(self) -> float:
        """Encoder counts per radian of motor angle."""
        return self.encoder_counts_per_rev / (2.0 * math.pi)

    @property
    def tach_V_per_rad_s(self) -> float:
        """A/D volts per rad/s of motor speed (tachometer through its divider)."""
        return self.tach_V_per_krpm / 1000.0 * 60.0 / (2.0 * math.pi) * self.tach_divider


def _num(t: dict, key: str, where: str, *, positive: bool = False, minimum: float | None = None):
    if key not in t:
        raise ParameterError(f"{where}.{key}: missing")
    v = t[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError(f"{where}.{key}: expected a finite number, got {v!r}")
    if positive and v <= 0:
        raise ParameterError(f"{where}.{key}: must be positive, got {v}")
    if minimum is not None and v < minimum:
        raise ParameterError(f"{where}.{key}: {v} is below {minimum}")
    return v


def _int(t: dict, key: str, where: str, lo: int, hi: int) -> int:
    v = _num(t, key, where)
    if int(v) != v or not lo <= v <= hi:
        raise ParameterError(f"{where}.{key}: expected an integer in [{lo}, {hi}], got {v}")
    return int(v)


def _vec(t: dict, key: str, where: str, n: int) -> tuple[float, ...]:
    v = t.get(key)
    if not isinstance(v, list) or len(v) != n:
        raise ParameterError(f"{where}.{key}: expected a list of {n} numbers")
    return tuple(float(_num({"x": x}, "x", f"{where}.{key}")) for x in v)


@lru_cache(maxsize=None)
def load_io(robot: str = "v15") -> IoParameters:
    """The I/O parameters of the named robot (its ``io`` table)."""
    where = f"robots.{robot}.io"
    t = robot_section(robot, "io")
    C = np.asarray(t.get("force_calibration"), dtype=float)
    if C.shape != (6, 8) or not np.all(np.isfinite(C)):
        raise ParameterError(f"{where}.force_calibration: expected 6 rows of 8 numbers")
    if np.linalg.matrix_rank(C) < 6:
        raise ParameterError(f"{where}.force_calibration: rank below 6")
    C.setflags(write=False)
    frame = t.get("force_sensor_frame", "tool")
    if frame not in SENSOR_FRAMES:
        raise ParameterError(f"{where}.force_sensor_frame: {frame!r} is not one of {SENSOR_FRAMES}")
    io = IoParameters(
        robot=robot,
        K_DAC=float(_num(t, "K_DAC", where, positive=True)),
        dac_bits=_int(t, "dac_bits", where, 2, 16),
        encoder_counts_per_rev=_int(t, "encoder_counts_per_rev", where, 1, 1 << 20),
        watchdog_full_scale_ms=float(_num(t, "watchdog_full_scale_ms", where, positive=True)),
        home_q=_vec(t, "home_q", where, 3),
        home_edge_offset_rev=_vec(t, "home_edge_offset_rev", where, 3),
        current_monitor_A_per_V=float(_num(t, "current_monitor_A_per_V", where, positive=True)),
        tach_V_per_krpm=float(_num(t, "tach_V_per_krpm", where, positive=True)),
        tach_divider=float(_num(t, "tach_divider", where, positive=True)),
        rti600_conversion_us=float(_num(t, "rti600_conversion_us", where, minimum=0.0)),
        rti600_busy_reads=_int(t, "rti600_busy_reads", where, 0, 1000),
        force_update_hz=float(_num(t, "force_update_hz", where, positive=True)),
        force_raw_counts_per_unit=float(_num(t, "force_raw_counts_per_unit", where, positive=True)),
        force_sensor_frame=frame,
        force_noise_N=float(_num(t, "force_noise_N", where, minimum=0.0)),
        force_noise_Nm=float(_num(t, "force_noise_Nm", where, minimum=0.0)),
        force_lb_to_N=float(_num(t, "force_lb_to_N", where, positive=True)),
        force_inlb_to_Nm=float(_num(t, "force_inlb_to_Nm", where, positive=True)),
        force_calibration=C,
    )
    for k, off in enumerate(io.home_edge_offset_rev):
        if not 0.0 < off < 1.0:
            raise ParameterError(
                f"{where}.home_edge_offset_rev[{k}]: {off} must lie strictly between 0 and 1 "
                "revolution, or the edge would coincide with a reference pulse")
    return io
