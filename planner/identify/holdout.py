"""Whether a fit holds: the identified model predicts the currents of a run
it was never fitted to, and its residual on each current monitor is compared
with what the RTI-600's noise and quantisation alone would leave.

- **The held-out run** (``three-joints`` of :mod:`planner.identify.excitation`
  by default) moves every joint at once; its equations are the fit's (the
  same torque balance, the same selection of sliding samples), built with the
  estimate.
- **The noise level** of a joint is the residual rms that the A/D card's
  noise would give with an exact model: the card's noise figure (V rms per
  conversion: the noise the excitations ran with, or with recordings that
  exist the figure of the card that made them; never below a quantisation
  step over sqrt 12) is drawn onto the held-out run's current monitors and
  tachometers (seeded) and the rise of the residual's mean square is the
  noise's share of it. It propagates through the whole equation: a
  tachometer's noise enters the acceleration (twice, a speed difference over
  a period), the friction and the Coriolis terms. **Choice:** a figure, not
  an estimate from the recordings: where the motors stand the servo still
  dithers (the tachometers' scatter there was 7 mV for a 3 mV card).
- **The amplifiers**: the fit takes the servo amplifier cards' figures as
  known (its model of a period, the current limit); over every recording,
  each current monitor's reading against the current its card's figures
  command (:func:`amplifier_gain`) must agree within :data:`GAIN_TOL`.
- **The verdict**: ``ratio`` = residual rms / noise level per joint; the fit
  holds (``fit_ok``) when no joint's ratio exceeds :data:`RATIO_LIMIT` and
  every amplifier is within its tolerance.
  The fit's own model of a period (the servo's transient inside a 10 ms
  period, docs/identification.md) leaves a residual of its own on top of the
  noise: on truths inside the fitted structure the worst ratio stays below
  about 2 (docs/identification.md, "Does the fit hold?"); a truth outside it
  (another link-2 mass, an amplifier gain off) gives more.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from planner.identify.fit import predicted_residuals
from planner.validation.measurement import Scaling

__all__ = ["RATIO_LIMIT", "HeldOut", "held_out_check"]

RATIO_LIMIT = 3.0        # residual rms over noise level, per current monitor
GAIN_TOL = 0.02          # the amplifier's gain as the current monitors show it, relative
GAIN_MIN_SAMPLES = 100   # samples of an amplifier for its gain
NOISE_DRAWS = 4          # noise draws onto the held-out run


@dataclass
class HeldOut:
    """The held-out run's verdict."""

    name: str
    residual_rms_A: np.ndarray     # per current monitor
    noise_rms_A: np.ndarray        # what the card's noise alone leaves there
    equations: np.ndarray          # per joint
    card_noise_V: float
    limit: float = RATIO_LIMIT
    samples: dict = field(default_factory=dict, repr=False)
    amplifier_gain: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    gain_tol: float = GAIN_TOL

    @property
    def gain_ok(self) -> np.ndarray:
        return np.abs(self.amplifier_gain - 1.0) <= self.gain_tol

    @property
    def ratio(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            r = self.residual_rms_A / self.noise_rms_A
        return np.where(self.equations > 0, r, np.nan)

    @property
    def worst_joint(self) -> int:
        """1-based; the joint of the largest ratio."""
        r = np.nan_to_num(self.ratio, nan=-1.0)
        return int(np.argmax(r)) + 1

    @property
    def fit_ok(self) -> bool:
        r = self.ratio
        return bool(np.all(self.equations > 0) and np.all(r <= self.limit)
                    and np.all(self.gain_ok))

    def verdict(self) -> str:
        """One line."""
        j = self.worst_joint
        r = self.ratio[j - 1]
        res, lev = self.residual_rms_A[j - 1] * 1000, self.noise_rms_A[j - 1] * 1000
        if not np.all(self.equations > 0):
            missing = [k + 1 for k in range(3) if self.equations[k] == 0]
            return (f"fit not validated: held-out run {self.name} has no sliding sample of "
                    f"joint {', '.join(map(str, missing))}")
        if not np.all(self.gain_ok):
            k = int(np.nanargmax(np.abs(self.amplifier_gain - 1.0)))
            g = self.amplifier_gain[k]
            return (f"FIT DOES NOT HOLD: on held-out run {self.name} servo amplifier {k + 1} "
                    f"gives {g:.3f} times the current its card's figures command "
                    f"(K_SF K_P (K_DAC counts - K_tach omega); tolerance {self.gain_tol:.0%}): "
                    "the amplifier is not the one the model takes as known")
        if self.fit_ok:
            return (f"fit holds: on held-out run {self.name} the worst joint ({j}) misses by "
                    f"{res:.0f} mA rms, {r:.2f} times the A/D noise's {lev:.0f} mA "
                    f"(limit {self.limit:g})")
        return (f"FIT DOES NOT HOLD: on held-out run {self.name} joint {j}'s current misses by "
                f"{res:.0f} mA rms, {r:.1f} times the A/D noise's {lev:.0f} mA (limit "
                f"{self.limit:g}): the model does not explain the robot")

    def as_dict(self) -> dict:
        return {"fit_ok": self.fit_ok, "worst_joint": self.worst_joint,
                "ratio": _finite(self.ratio[self.worst_joint - 1]),
                "held_out": {"run": self.name,
                             "residual_rms_A": [_finite(x) for x in self.residual_rms_A],
                             "noise_rms_A": [_finite(x) for x in self.noise_rms_A],
                             "ratio": [_finite(x) for x in self.ratio],
                             "equations": [int(x) for x in self.equations],
                             "card_noise_V": round(float(self.card_noise_V), 6),
                             "amplifier_gain": [_finite(x) for x in self.amplifier_gain],
                             "gain_tol": self.gain_tol,
                             "limit": self.limit}}


def _finite(x) -> float | None:
    x = float(x)
    return round(x, 6) if np.isfinite(x) else None


def held_out_check(fit, run, noise_V: float, all_runs=(), robot="v15",
                   seed: int = 0) -> HeldOut:
    """The verdict of ``fit`` on the held-out ``run``, for an A/D card of
    ``noise_V`` rms noise per conversion; the amplifiers' gain from
    ``all_runs`` (every recording: that check needs no fit)."""
    scaling = Scaling.for_robot("v15")
    sigma = max(float(noise_V), scaling.calibration.volts_per_code / np.sqrt(12.0))
    res, samples = predicted_residuals(fit, run, robot)
    n = np.array([len(r) for r in res])
    ms = np.array([np.mean(r ** 2) if len(r) else np.nan for r in res])
    rng = np.random.default_rng(seed)
    rise = np.zeros(3)
    for _ in range(NOISE_DRAWS):
        noisy = replace(run, current=run.current + rng.normal(0.0, sigma, run.current.shape)
                        * scaling.A_per_V,
                        omega=run.omega + rng.normal(0.0, sigma, run.omega.shape)
                        / scaling.V_per_rad_s)
        more, _ = predicted_residuals(fit, noisy, robot)
        rise += np.array([np.mean(r ** 2) if len(r) else np.nan for r in more]) - ms
    noise = np.sqrt(np.maximum(rise / NOISE_DRAWS, 0.0))
    # the card's own quantisation of the current reading, at the least
    noise = np.maximum(noise, 2.0 * scaling.delta_i / np.sqrt(12.0))
    return HeldOut(run.name, np.sqrt(ms), noise, n, sigma, samples=samples,
                   amplifier_gain=amplifier_gain(list(all_runs) or [run], scaling))


def amplifier_gain(runs, scaling: Scaling) -> np.ndarray:
    """Per servo amplifier, the current monitors' reading over the current its
    card's figures command, K_SF K_P (K_DAC counts - K_tach omega) (plant.md:
    an ideal current loop; the counts the last cycle wrote), over every
    sample of every run with servo power on and inside the limit. An
    instrumental-variable estimate, the D/A voltage the instrument: a plain
    regression on the command would be biased low by the tachometer's noise
    in it (0.3 A rms at 3 mV)."""
    out = np.full(3, np.nan)
    for j in range(3):
        z, x, y = [], [], []
        for run in runs:
            if run.counts is None:
                continue
            v = run.counts[:, j] * scaling.K_DAC
            command = scaling.K_SF * scaling.K_P * (v - scaling.K_tach * run.omega[:, j])
            ok = (run.servo_on & (np.abs(command) < scaling.i_max - 1.0)
                  & (np.abs(run.current[:, j]) < scaling.i_max - 1.0))
            z.append(v[ok])
            x.append(command[ok])
            y.append(run.current[ok, j])
        if not z or sum(len(a) for a in z) < GAIN_MIN_SAMPLES:
            continue
        z, x, y = (np.concatenate(a) for a in (z, x, y))
        zc = z - z.mean()
        den = float(zc @ (x - x.mean()))
        if den != 0.0:
            out[j] = float(zc @ (y - y.mean())) / den
    return out
