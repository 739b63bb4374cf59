"""Energy measured the way the original experiment measured the real robot:
from the RTI-600's sampled current-monitor and divided-tachometer channels
(12 bits, offset binary over +-10 V), with per-channel plausibility checks.

The one energy (docs/validation.md, "One energy"): what a drive draws from
its supply, per drive the positive part of ``v_a i`` with ``v_a = (R_a +
R_Tr) i + K_m omega`` (the bridge cannot store what the mechanism returns),
summed over the drives - the quantity the plant FMU integrates as
``energy_total`` and the planner's model optimises. Per sample and joint::

    i = 4 A/V * monitor volts                      (current monitor)
    omega = volts / (10 V per 1000 rpm * 0.25)     (motor speed, divided tachometer)
    p = max(0, (R_a + R_Tr) i^2 + K_m i omega)     (supply power of the drive)

Each sample stands for the time nearer to it than to any other sample (the
first and the last for half a sample period on their outer side), clipped to
the energy window: with the samples half-way between two D/A writes (CPU_0's
phase) that is the midpoint rule over the controller's periods. The seed's
own formula, ``max(0, K_m i omega) + i^2 (R_a + R_Tr)``, which also charges
the copper loss while a drive regenerates, is kept as a named second figure
(``seed_formula_J``). The measurement is the software's: codes become volts,
amperes and rad/s through the control software's calibration
(controller/calibration.toml, not the emulated hardware's figures), on the
channels of the wiring (hil_interface.addresses). The voltage of a code is
the middle of its interval, so a reading is within half a step (LSB/2 = 2.44
mV) of the true voltage: 9.77 mA of current, 0.102 rad/s of motor speed.
:func:`quantisation_bound` turns that into a worst-case bound on the energy:
per sample, ``K_m (|i| d_omega + |omega| d_i + d_i d_omega) + (R_a + R_Tr) (2
|i| d_i + d_i^2)`` (the positive part does not increase a difference).

Plausibility (docs/validation.md):

- a current monitor at a rail of the converter, or beyond the amplifier's
  18.2 A limit, is implausible;
- a tachometer must agree with the encoders: over every ``window_ms`` its
  integrated speed and the motor angle change the encoders counted (joint
  angles through the inverse transmission) may differ by ``speed_tol``
  (mean rad/s);
- a current monitor must agree with the servo amplifier it monitors: the
  card is a velocity servo with an ideal current loop, so the current is
  ``clip(K_SF K_P (K_DAC counts - K_tach omega), +-i_max)`` with servo
  power on (0 without), from the counts the controller wrote last and the
  tachometer's speed; more than ``current_tol`` off in ``persist``
  consecutive samples is implausible.

>>> s = Scaling.for_robot("v15")
>>> round(s.delta_i, 6), round(s.delta_omega, 4)
(0.009766, 0.1023)
>>> float(s.current([2048])[0])              # the middle of code 2048's interval, 4 A/V
0.009765625
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import lru_cache

import numpy as np

from controller.calibration import Calibration, calibration
from controller.processes.cpu0.rti600_server import read_channels
from planner.drive_model import seed_power, supply_power
from hil_interface.addresses import CURRENT_MONITOR, TACHOMETER
from robot_model.parameters import load_robot

__all__ = [
    "ChannelCheck",
    "ControllerCycles",
    "EnergyMeasurement",
    "MotorSamples",
    "Scaling",
    "check_channels",
    "measure",
    "quantisation_bound",
    "read_motor_channels",
    "sample_weights",
    "sampled_energy",
]


@dataclass(frozen=True)
class Scaling:
    """What the measurement knows about the robot: channel assignment and
    the software's calibration of the I/O hardware, drive constants of the
    energy formula, and the servo amplifier card (for the current
    plausibility check)."""

    calibration: Calibration
    current_channels: tuple[int, int, int]
    tach_channels: tuple[int, int, int]
    A_per_V: float
    V_per_rad_s: float
    K_m: np.ndarray
    R: np.ndarray                     # R_a + R_Tr per drive
    i_max: float
    K_SF: float
    K_P: float
    K_tach: float
    v_in_max: float
    K_DAC: float
    dac_min: int
    dac_max: int
    joint_to_motor: np.ndarray        # inverse transmission

    @classmethod
    @lru_cache(maxsize=None)
    def for_robot(cls, robot: str = "v15") -> "Scaling":
        r = load_robot(robot)
        io = calibration(robot)
        d, a = r.drives, r.amplifier
        return cls(io, tuple(CURRENT_MONITOR), tuple(TACHOMETER),
                   float(io.current_monitor_A_per_V), float(io.tach_V_per_rad_s),
                   np.asarray(d.K_m, float), np.asarray(d.R_a, float) + np.asarray(d.R_Tr, float),
                   float(d.i_max), float(a.K_SF), float(a.K_P), float(a.K_tach),
                   float(a.v_in_max), float(io.K_DAC), int(io.dac_min), int(io.dac_max),
                   np.linalg.inv(np.asarray(d.motor_to_joint, float)))

    @property
    def channels(self) -> list[int]:
        """The six channels one sample reads: current monitors, then tachometers."""
        return list(self.current_channels) + list(self.tach_channels)

    @property
    def delta_i(self) -> float:
        """Largest current error of a reading (half a code step), A."""
        return self.calibration.volts_per_code / 2.0 * self.A_per_V

    @property
    def delta_omega(self) -> float:
        """Largest motor speed error of a reading (half a code step), rad/s."""
        return self.calibration.volts_per_code / 2.0 / self.V_per_rad_s

    def current(self, codes) -> np.ndarray:
        """Amperes of current-monitor codes."""
        return self.calibration.volts_of_code(np.asarray(codes, dtype=float)) * self.A_per_V

    def speed(self, codes) -> np.ndarray:
        """Motor speeds (rad/s) of tachometer codes."""
        return self.calibration.volts_of_code(np.asarray(codes, dtype=float)) / self.V_per_rad_s

    def current_code(self, current) -> np.ndarray:
        """The codes a record's currents (A) were read from."""
        return self.calibration.code_of_volts(np.asarray(current, dtype=float) / self.A_per_V)

    def speed_code(self, speed) -> np.ndarray:
        """The codes a record's motor speeds (rad/s) were read from."""
        return self.calibration.code_of_volts(np.asarray(speed, dtype=float) * self.V_per_rad_s)

    def amplifier_current(self, counts, omega, powered) -> np.ndarray:
        """The current the velocity servo gives for D/A counts and motor speed."""
        c = np.clip(np.asarray(counts, float), self.dac_min, self.dac_max)
        v = np.clip(self.K_DAC * c, -self.v_in_max, self.v_in_max)
        i = np.clip(self.K_SF * self.K_P * (v - self.K_tach * np.asarray(omega, float)),
                    -self.i_max, self.i_max)
        return np.where(np.asarray(powered, bool), i, 0.0)


# ---------------------------------------------------------------- the data


@dataclass
class MotorSamples:
    """RTI-600 readings: one row per sample at ``t_ms`` (virtual ms), the
    12-bit codes of the current monitors and the tachometers of joints 1-3."""

    t_ms: np.ndarray
    current_code: np.ndarray
    tach_code: np.ndarray

    def __post_init__(self) -> None:
        self.t_ms = np.asarray(self.t_ms, dtype=np.int64).reshape(-1)
        self.current_code = np.asarray(self.current_code, dtype=np.int64).reshape(-1, 3)
        self.tach_code = np.asarray(self.tach_code, dtype=np.int64).reshape(-1, 3)

    def __len__(self) -> int:
        return len(self.t_ms)

    def in_window(self, t_from_ms=None, t_to_ms=None) -> tuple["MotorSamples", np.ndarray]:
        """The samples whose share of time falls in [t_from_ms, t_to_ms), and
        those shares in seconds (:func:`sample_weights`)."""
        w = sample_weights(self.t_ms, t_from_ms, t_to_ms)
        keep = w > 0
        return MotorSamples(self.t_ms[keep], self.current_code[keep], self.tach_code[keep]), \
            w[keep]

    def window(self, t_from_ms=None, t_to_ms=None) -> "MotorSamples":
        keep = np.ones(len(self.t_ms), bool)
        if t_from_ms is not None:
            keep &= self.t_ms >= t_from_ms
        if t_to_ms is not None:
            keep &= self.t_ms < t_to_ms
        return MotorSamples(self.t_ms[keep], self.current_code[keep], self.tach_code[keep])


@dataclass
class ControllerCycles:
    """What CPU_2 saw and did, one row per control cycle: the measured joint
    angles (encoders), the servo counts written, servo power commanded."""

    t_ms: np.ndarray
    q: np.ndarray
    servo_counts: np.ndarray
    servo_on: np.ndarray

    def __post_init__(self) -> None:
        self.t_ms = np.asarray(self.t_ms, dtype=np.int64).reshape(-1)
        self.q = np.asarray(self.q, dtype=float).reshape(-1, 3)
        self.servo_counts = np.asarray(self.servo_counts, dtype=np.int64).reshape(-1, 3)
        self.servo_on = np.asarray(self.servo_on, dtype=bool).reshape(-1)


def read_motor_channels(client, scaling: Scaling) -> tuple[list[int], list[int]]:
    """One sample through the RTI-600 registers (select, busy, read), as
    CPU_0's server reads them: (current codes, tachometer codes)."""
    codes = read_channels(client, scaling.channels)
    return codes[:3], codes[3:]


# ---------------------------------------------------------------- energy


def sample_weights(t_ms, t_from_ms=None, t_to_ms=None) -> np.ndarray:
    """Seconds each sample stands for: the time nearer to it than to its
    neighbours (the first and the last half the median spacing on their outer
    side), clipped to [t_from_ms, t_to_ms).

    >>> sample_weights([10, 20, 30], 5, 35).tolist()
    [0.01, 0.01, 0.01]
    >>> sample_weights([10, 20, 40], 5, 35).tolist()     # a missing sample: shared by its neighbours
    [0.01, 0.015, 0.005]
    """
    t = np.asarray(t_ms, float)
    if len(t) == 0:
        return np.zeros(0)
    half = float(np.median(np.diff(t))) / 2.0 if len(t) > 1 else 0.0
    mid = (t[1:] + t[:-1]) / 2.0
    lo = np.concatenate([[t[0] - half], mid])
    hi = np.concatenate([mid, [t[-1] + half]])
    if t_from_ms is not None:
        lo = np.maximum(lo, float(t_from_ms))
    if t_to_ms is not None:
        hi = np.minimum(hi, float(t_to_ms))
    return np.maximum(0.0, hi - lo) / 1000.0


def sampled_energy(current, omega, weights, K_m, R) -> np.ndarray:
    """Per joint: the supply energy (J) of samples of current and motor speed
    with their weights (s); the measurement's rule applied to any signals
    (the plant's own at the sample instants gives the sampling's share)."""
    p = supply_power(np.asarray(current, float).reshape(-1, len(K_m)),
                     np.asarray(omega, float).reshape(-1, len(K_m)), K_m, R)
    return (p * np.asarray(weights, float).reshape(-1, 1)).sum(axis=0)


def quantisation_bound(current, omega, dt, scaling: Scaling) -> np.ndarray:
    """Worst-case energy error (J) per joint of 12-bit readings within half a
    step of the truth (see the module text), for measured currents and speeds."""
    i = np.abs(np.asarray(current, float)).reshape(-1, 3)
    w = np.abs(np.asarray(omega, float)).reshape(-1, 3)
    di, dw = scaling.delta_i, scaling.delta_omega
    per = scaling.K_m * (i * dw + w * di + di * dw) + scaling.R * (2 * i * di + di * di)
    return (per * np.asarray(dt, float).reshape(-1, 1)).sum(axis=0)


# ---------------------------------------------------------------- plausibility


@dataclass
class ChannelCheck:
    """The verdict on one A/D channel."""

    channel: int
    signal: str                  # e.g. "current monitor, joint 2"
    joint: int
    plausible: bool
    reason: str = ""
    first_bad_ms: int | None = None
    worst: float = 0.0           # largest residual seen (unit below)
    unit: str = ""
    checked: int = 0             # samples (or windows) checked

    def as_dict(self) -> dict:
        return asdict(self)


def _runs(bad: np.ndarray, persist: int) -> int | None:
    """Index of the first sample of the first run of ``persist`` bad samples."""
    n = 0
    for k, b in enumerate(bad):
        n = n + 1 if b else 0
        if n >= persist:
            return k - persist + 1
    return None


def _motor_angles(cycles: ControllerCycles, scaling: Scaling) -> np.ndarray:
    """Motor angles from the encoders (up to a constant): inverse transmission
    of the measured joint angles."""
    return cycles.q @ scaling.joint_to_motor.T


def _check_tachometer(j, t, w, cycles, scaling, speed_tol, window_ms) -> ChannelCheck:
    """Tachometer j against the encoders: integrated speed against counted
    motor angle, window by window."""
    c = ChannelCheck(scaling.tach_channels[j], f"tachometer, joint {j + 1}", j + 1, True,
                     unit="rad/s")
    if cycles is None or len(cycles.t_ms) < 2 or len(t) < 2:
        return c
    theta = _motor_angles(cycles, scaling)[:, j]
    idx = np.nonzero((t >= cycles.t_ms[0]) & (t <= cycles.t_ms[-1]))[0]
    step = max(1, int(round(window_ms / max(1.0, float(np.median(np.diff(t)))))))
    worst, first = 0.0, None
    for a in range(0, len(idx) - step, step):
        k0, k1 = idx[a], idx[a + step]
        ts = t[k0:k1 + 1] / 1000.0
        integral = float(np.trapezoid(w[k0:k1 + 1, j], ts))
        counted = float(np.interp(t[k1], cycles.t_ms, theta) - np.interp(t[k0], cycles.t_ms, theta))
        r = (integral - counted) / (ts[-1] - ts[0])
        c.checked += 1
        worst = r if abs(r) > abs(worst) else worst
        if abs(r) > speed_tol and first is None:
            first = int(t[k0])
    c.worst = round(float(worst), 6)
    if first is not None:
        c.plausible, c.first_bad_ms = False, first
        c.reason = (f"disagrees with the encoders: mean speed {worst:+.3g} rad/s off over "
                    f"{window_ms} ms (tolerance {speed_tol:g})")
    return c


def _check_current_monitor(j, t, i, w, codes, cycles, scaling, tach_ok, current_tol,
                           persist) -> ChannelCheck:
    """Current monitor j: its range, then against the amplifier it monitors."""
    c = ChannelCheck(scaling.current_channels[j], f"current monitor, joint {j + 1}", j + 1,
                     True, unit="A")
    rail = (codes <= 0) | (codes >= 4095)
    bad_range = rail | (np.abs(i[:, j]) > scaling.i_max + 2 * scaling.delta_i)
    if bad_range.any():
        k = int(np.argmax(bad_range))
        c.plausible, c.first_bad_ms, c.worst = False, int(t[k]), round(float(i[k, j]), 6)
        c.reason = (f"reads {i[k, j]:+.3g} A: " + ("at the converter's rail" if rail[k] else
                                                   f"beyond the amplifier's {scaling.i_max:g} A limit"))
        return c
    if cycles is None or not len(cycles.t_ms):
        return c
    if not tach_ok:
        c.reason = "not checked: its tachometer is implausible"
        return c
    # the counts in force at each sample: those of the last cycle before it
    last = np.searchsorted(cycles.t_ms, t, side="left") - 1
    k_idx = np.nonzero(last >= 0)[0]
    cyc = last[k_idx]
    expected = scaling.amplifier_current(cycles.servo_counts[cyc][:, j:j + 1], w[k_idx, j:j + 1],
                                         cycles.servo_on[cyc][:, None])[:, 0]
    r = i[k_idx, j] - expected
    c.checked = int(len(r))
    if len(r):
        c.worst = round(float(r[np.argmax(np.abs(r))]), 6)
    first = _runs(np.abs(r) > current_tol, persist)
    if first is not None:
        k = int(k_idx[first])
        c.plausible, c.first_bad_ms = False, int(t[k])
        c.reason = (f"disagrees with its amplifier: reads {i[k, j]:+.3g} A where the servo gives "
                    f"{expected[first]:+.3g} A (tolerance {current_tol:g} A, {persist} samples "
                    "in a row)")
    return c


def check_channels(samples: MotorSamples, cycles: ControllerCycles | None, scaling: Scaling,
                   current_tol: float = 0.5, speed_tol: float = 0.5, window_ms: int = 200,
                   persist: int = 3) -> list[ChannelCheck]:
    """Plausibility of the six channels (see the module text), current
    monitors first. Without the controller's cycles only the range check runs."""
    i = scaling.current(samples.current_code)
    w = scaling.speed(samples.tach_code)
    t = samples.t_ms
    tachs = [_check_tachometer(j, t, w, cycles, scaling, speed_tol, window_ms) for j in range(3)]
    currents = [_check_current_monitor(j, t, i, w, samples.current_code[:, j], cycles, scaling,
                                       tachs[j].plausible, current_tol, persist) for j in range(3)]
    return currents + tachs


# ---------------------------------------------------------------- the measurement


@dataclass
class EnergyMeasurement:
    """The energy of a window of samples and the verdict on the channels."""

    energy_J: float
    per_joint_J: list[float]
    seed_formula_J: float             # the seed's formula on the same samples (named, not the energy)
    quantisation_bound_J: float
    quantisation_bound_per_joint_J: list[float]
    samples: int
    sample_period_ms: float | None
    t_from_ms: int | None
    t_to_ms: int | None
    peak_current_A: list[float]
    overcurrent: bool
    channels: list[ChannelCheck] = field(default_factory=list)

    @property
    def implausible(self) -> list[ChannelCheck]:
        return [c for c in self.channels if not c.plausible]

    def as_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = [c.as_dict() for c in self.channels]
        d["implausible_channels"] = [c.channel for c in self.implausible]
        return d


def measure(samples: MotorSamples, cycles: ControllerCycles | None = None,
            scaling: Scaling | None = None, t_from_ms: int | None = None,
            t_to_ms: int | None = None, **check_options) -> EnergyMeasurement:
    """The measured energy of the window [t_from_ms, t_to_ms) (each sample
    weighted by its share of time in it, :func:`sample_weights`) and the
    channel checks (over all samples given: a channel gone wrong before the
    window is as implausible)."""
    scaling = scaling or Scaling.for_robot("v15")
    # every sample whose share of time falls in the window, with that share
    win, dt = samples.in_window(t_from_ms, t_to_ms)
    i = scaling.current(win.current_code)
    w = scaling.speed(win.tach_code)
    per_joint = sampled_energy(i, w, dt, scaling.K_m, scaling.R) if len(dt) else np.zeros(3)
    seed = float((seed_power(i, w, scaling.K_m, scaling.R) * dt[:, None]).sum()) if len(dt) else 0.0
    peak = np.abs(i).max(axis=0) if len(i) else np.zeros(3)
    period = float(np.median(np.diff(win.t_ms))) if len(win.t_ms) > 1 else None
    bound = quantisation_bound(i, w, dt, scaling)
    return EnergyMeasurement(
        energy_J=float(per_joint.sum()), per_joint_J=[float(x) for x in per_joint],
        seed_formula_J=seed, quantisation_bound_J=float(bound.sum()),
        quantisation_bound_per_joint_J=[float(x) for x in bound], samples=int(len(win)),
        sample_period_ms=period, t_from_ms=t_from_ms, t_to_ms=t_to_ms,
        peak_current_A=[float(x) for x in peak],
        overcurrent=bool(np.any(peak >= scaling.i_max - scaling.delta_i)),
        channels=check_channels(samples, cycles, scaling, **check_options))
