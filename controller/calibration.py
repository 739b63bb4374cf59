"""The control software's calibration data: what CPU_0's device servers and
CPU_2's controller know of the I/O hardware beyond its manual (addresses, bit
layouts and the RTI-600 channel assignment are hil_interface.addresses). The
original software carried these as constants; here they are a table per
robot of controller/calibration.toml (docs/calibration.md):

- the servo drivers' D/A scale and resolution, the encoders' counts per motor
  revolution, the watchdog's full-scale time, the joint angles at home;
- the A/D scales: the RTI-600's code to volts, the current monitors' amperes
  per volt, the tachometers' volts per 1000 rpm and their divider;
- the force sensor: calibration matrix C, raw counts per unit, the units, the
  sensor's axes.

The emulated hardware is built from its own figures (robots.toml
``[robots.NAME.io]``, io_emulator.io_parameters); the two start equal. Each
side converts with its own figures, so a calibration error of one side shows
as an error of the software's readings instead of cancelling out.

>>> cal = calibration("v15")
>>> cal.encoder_counts_per_rev, cal.K_DAC
(4000, 0.0049)
>>> cal.volts_of_code(2048), cal.volts_of_code(0)       # the middle of a code's interval
(0.00244140625, -9.99755859375)
>>> int(cal.code_of_volts(cal.volts_of_code(3000)))
3000
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from robot_model.parameters import ParameterError, robot_lineage
from v15base.toml_fields import Fields

__all__ = ["CALIBRATION_TOML", "Calibration", "SENSOR_FRAMES", "calibration", "load_calibration"]

CALIBRATION_TOML = Path(__file__).with_name("calibration.toml")
SENSOR_FRAMES = ("tool", "base")


@dataclass(frozen=True)
class Calibration:
    """The software's figures of one robot's I/O hardware (see the module text)."""

    robot: str
    K_DAC: float
    dac_bits: int
    encoder_counts_per_rev: int
    watchdog_full_scale_ms: float
    home_q: tuple[float, float, float]
    current_monitor_A_per_V: float
    tach_V_per_krpm: float
    tach_divider: float
    rti600_bits: int
    rti600_full_scale_V: float
    force_raw_counts_per_unit: float
    force_sensor_frame: str
    force_lb_to_N: float
    force_inlb_to_Nm: float
    force_calibration: np.ndarray  # (6, 8), read-only

    # ---- servo drivers and encoders ----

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

    # ---- RTI-600 and the signals on its channels ----

    @property
    def volts_per_code(self) -> float:
        """One RTI-600 code step (20 V / 4096)."""
        return 2.0 * self.rti600_full_scale_V / (1 << self.rti600_bits)

    def volts_of_code(self, code):
        """The voltage in the middle of an offset-binary code's interval (an
        int gives a float, an array an array): the software's one RTI-600
        conversion."""
        return (code + 0.5) * self.volts_per_code - self.rti600_full_scale_V

    def code_of_volts(self, volts) -> np.ndarray:
        """The code whose interval middle is ``volts`` (for records that carry
        the reconstructed volts)."""
        v = np.asarray(volts, dtype=float)
        lsb = self.volts_per_code
        return np.rint((v + self.rti600_full_scale_V - lsb / 2.0) / lsb).astype(np.int64)

    @property
    def tach_V_per_rad_s(self) -> float:
        """A/D volts per rad/s of motor speed (tachometer through its divider)."""
        return self.tach_V_per_krpm / 1000.0 * 60.0 / (2.0 * math.pi) * self.tach_divider

    # ---- force sensor ----

    def raw_to_wrench(self, raw) -> np.ndarray:
        """The wrench (N, N m, sensor frame) of eight raw gauge values: F = C raw
        with the units, before bias and tool transform."""
        r = np.asarray(raw, dtype=float)
        units = np.array([self.force_lb_to_N] * 3 + [self.force_inlb_to_Nm] * 3)
        return self.force_calibration @ (r / self.force_raw_counts_per_unit) * units


def calibration(robot="v15") -> Calibration:
    """The software's calibration of a robot (a name of robots.toml or a Robot;
    a robot derived from another one, such as a truth or robot file, has its
    base's, as has a robots.toml robot without a table of its own)."""
    name = robot if isinstance(robot, str) else (getattr(robot, "io_robot", "") or robot.name)
    return load_calibration(name)


def load_calibration(robot: str = "v15", path: Path | str = CALIBRATION_TOML) -> Calibration:
    """The calibration table of ``robot`` in the file ``path`` (or of the
    nearest robot it starts from); ParameterError names the file and field."""
    return _load(robot, str(path))


@lru_cache(maxsize=None)
def _load(robot: str, source: str) -> Calibration:
    tables = _tables(source)
    for name in robot_lineage(robot):
        if name in tables:
            return _parse(source, name, tables[name]) if name == robot else _load(name, source)
    raise ParameterError(f"{source}: [robots.{robot}]: missing (no calibration for it or "
                         f"its base; calibrated: {', '.join(tables) or 'none'})")


def _tables(source: str) -> dict:
    try:
        with open(source, "rb") as fh:
            doc = tomllib.load(fh)
    except OSError as exc:
        raise ParameterError(f"{source}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{source}: not valid TOML ({exc})") from None
    robots = doc.get("robots")
    if not isinstance(robots, dict) or set(doc) != {"robots"}:
        raise ParameterError(f"{source}: expected only [robots.NAME] tables")
    return robots


def _parse(source: str, name: str, table) -> Calibration:
    f = Fields(source, table, f"[robots.{name}]", ParameterError)
    C = _matrix(f, "force_calibration")
    cal = Calibration(
        robot=name,
        K_DAC=f.number("K_DAC", positive=True),
        dac_bits=f.integer("dac_bits", minimum=2, maximum=16),
        encoder_counts_per_rev=f.integer("encoder_counts_per_rev", minimum=1, maximum=1 << 20),
        watchdog_full_scale_ms=f.number("watchdog_full_scale_ms", positive=True),
        home_q=tuple(f.numbers("home_q", 3)),
        current_monitor_A_per_V=f.number("current_monitor_A_per_V", positive=True),
        tach_V_per_krpm=f.number("tach_V_per_krpm", positive=True),
        tach_divider=f.number("tach_divider", positive=True),
        rti600_bits=f.integer("rti600_bits", minimum=2, maximum=16),
        rti600_full_scale_V=f.number("rti600_full_scale_V", positive=True),
        force_raw_counts_per_unit=f.number("force_raw_counts_per_unit", positive=True),
        force_sensor_frame=f.string("force_sensor_frame", choices=SENSOR_FRAMES),
        force_lb_to_N=f.number("force_lb_to_N", positive=True),
        force_inlb_to_Nm=f.number("force_inlb_to_Nm", positive=True),
        force_calibration=C,
    )
    f.done()
    return cal


def _matrix(f: Fields, key: str) -> np.ndarray:
    rows = f.get(key)
    if not isinstance(rows, list) or len(rows) != 6:
        f.fail(key, "expected 6 rows of 8 numbers")
    C = np.array([Fields(f.source, {f"[{i}]": r}, f.name(key), ParameterError).numbers(f"[{i}]", 8)
                  for i, r in enumerate(rows)])
    if np.linalg.matrix_rank(C) < 6:
        f.fail(key, "rank below 6 (the six wrench components are not all measured)")
    C.setflags(write=False)
    return C
