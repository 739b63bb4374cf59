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

from robot_model.parameters import ParameterError, RobotFields, robot_section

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


@lru_cache(maxsize=None)
def load_io(robot: str = "v15") -> IoParameters:
    """The I/O parameters of the named robot (its ``io`` table)."""
    where = f"robots.{robot}.io"
    t = robot_section(robot, "io")
    f = RobotFields(t, where)
    C = f.array("force_calibration", (6, 8))         # read-only
    if np.linalg.matrix_rank(C) < 6:
        f.fail("force_calibration", "rank below 6")
    frame = f.string("force_sensor_frame", "tool", choices=SENSOR_FRAMES)
    io = IoParameters(
        robot=robot,
        K_DAC=f.number("K_DAC", positive=True),
        dac_bits=f.integer("dac_bits", minimum=2, maximum=16),
        encoder_counts_per_rev=f.integer("encoder_counts_per_rev", minimum=1, maximum=1 << 20),
        watchdog_full_scale_ms=f.number("watchdog_full_scale_ms", positive=True),
        home_q=tuple(f.numbers("home_q", 3)),
        home_edge_offset_rev=tuple(f.numbers("home_edge_offset_rev", 3)),
        current_monitor_A_per_V=f.number("current_monitor_A_per_V", positive=True),
        tach_V_per_krpm=f.number("tach_V_per_krpm", positive=True),
        tach_divider=f.number("tach_divider", positive=True),
        rti600_conversion_us=f.number("rti600_conversion_us", minimum=0.0),
        rti600_busy_reads=f.integer("rti600_busy_reads", minimum=0, maximum=1000),
        force_update_hz=f.number("force_update_hz", positive=True),
        force_raw_counts_per_unit=f.number("force_raw_counts_per_unit", positive=True),
        force_sensor_frame=frame,
        force_noise_N=f.number("force_noise_N", minimum=0.0),
        force_noise_Nm=f.number("force_noise_Nm", minimum=0.0),
        force_lb_to_N=f.number("force_lb_to_N", positive=True),
        force_inlb_to_Nm=f.number("force_inlb_to_Nm", positive=True),
        force_calibration=C,
    )
    for k, off in enumerate(io.home_edge_offset_rev):
        if not 0.0 < off < 1.0:
            raise ParameterError(
                f"{where}.home_edge_offset_rev[{k}]: {off} must lie strictly between 0 and 1 "
                "revolution, or the edge would coincide with a reference pulse")
    return io
