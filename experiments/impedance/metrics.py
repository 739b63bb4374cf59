"""Metrics of the impedance scenarios, computed from the recorded response
without assuming the values the model is expected to give.

- :func:`fit_step_response`: least-squares fit of a second-order step
  response (any damping: under-, critically or overdamped) with a dead time,
  y(t) = y_f + (y_0 - y_f) h(t - t_d) for a system at rest at y_0 before the
  step; gives the natural frequency and the damping ratio. The start values
  come from the data (overshoot and time of the peak, or the 63 % rise time)
  and several damping guesses, the best fit wins.
- :func:`settling_time`: the time after the event from which the signal stays
  within a band around its final value.
- :func:`contact_episodes` and :func:`bounces`: intervals where the contact
  force is positive; a bounce is a new contact after the force returned to
  zero.

>>> t = np.arange(0.0, 10.0, 0.01)
>>> y = 0.1 * (1.0 - step_shape(t, 2.0, 0.2))
>>> fit = fit_step_response(t, y, y0=0.0)
>>> round(fit.natural_frequency, 3), round(fit.damping_ratio, 3), round(fit.final, 4)
(2.0, 0.2, 0.1)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

__all__ = ["StepFit", "bounces", "contact_episodes", "final_value", "fit_step_response",
           "settling_time", "step_shape"]


def step_shape(t, wn: float, zeta: float) -> np.ndarray:
    """h(t): the normalised free response of a second-order system released
    from unit displacement at rest (1 at t = 0, -> 0), zero derivative at 0;
    t < 0 gives 1."""
    t = np.asarray(t, float)
    tt = np.maximum(t, 0.0)
    if abs(zeta - 1.0) < 1e-6:
        h = (1.0 + wn * tt) * np.exp(-wn * tt)
    else:
        r = np.sqrt(complex(zeta * zeta - 1.0))
        s1, s2 = wn * (-zeta + r), wn * (-zeta - r)
        h = ((s2 * np.exp(s1 * tt) - s1 * np.exp(s2 * tt)) / (s2 - s1)).real
    return np.where(t < 0.0, 1.0, h)


@dataclass(frozen=True)
class StepFit:
    natural_frequency: float   # rad/s
    damping_ratio: float
    final: float               # y_f
    dead_time: float           # s
    rms_residual: float        # in units of y

    @property
    def natural_frequency_hz(self) -> float:
        return self.natural_frequency / (2.0 * math.pi)


def _start_guesses(t: np.ndarray, y: np.ndarray, y0: float, yf: float) -> list[tuple]:
    d = yf - y0
    if d == 0.0:
        return [(1.0, 0.5)]
    u = (y - y0) / d                        # 0 -> 1
    over = float(u.max() - 1.0)
    guesses = []
    if over > 0.005:
        lo = math.log(over)
        zeta = -lo / math.sqrt(math.pi ** 2 + lo * lo)
        tp = float(t[int(np.argmax(u))])
        if tp > 0:
            guesses.append((math.pi / tp / math.sqrt(max(1e-6, 1 - zeta * zeta)), zeta))
    above = np.nonzero(u >= 1.0 - math.exp(-1.0))[0]
    if len(above) and t[above[0]] > 0:
        w = 1.0 / float(t[above[0]])
        guesses += [(w * f, z) for z in (0.2, 0.7, 1.0, 2.0) for f in (1.0, 2.0)]
    return guesses or [(1.0, 0.5)]


def fit_step_response(t, y, y0: float, max_dead_time: float = 0.3) -> StepFit:
    """Fit y(t) (t = 0 at the step; samples from t >= 0) by a second-order
    step response from rest at y0 (see the module text)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    n_tail = max(3, len(y) // 10)
    yf0 = float(np.mean(y[-n_tail:]))
    scale = abs(yf0 - y0) or 1.0

    def residual(p):
        wn, zeta, yf, td = p
        return (yf + (y0 - yf) * step_shape(t - td, wn, zeta) - y) / scale

    best = None
    for wn, zeta in _start_guesses(t, y, y0, yf0):
        p0 = [wn, min(max(zeta, 0.02), 9.0), yf0, 0.0]
        r = least_squares(residual, p0, bounds=([1e-3, 0.0, -np.inf, 0.0],
                                                [1e3, 10.0, np.inf, max_dead_time]),
                          x_scale=[wn, 0.2, scale, 0.01])
        if best is None or r.cost < best.cost:
            best = r
    wn, zeta, yf, td = best.x
    rms = float(np.sqrt(np.mean(best.fun ** 2)) * scale)
    return StepFit(float(wn), float(zeta), float(yf), float(td), rms)


def final_value(t, y, fit: StepFit, skip_periods: float = 2.0) -> float:
    """The value an underdamped response tends to: y_f of a linear least-
    squares fit of y_f + e^(-s t) (A cos w_d t + B sin w_d t) to the samples
    after ``skip_periods`` damped periods, with s and w_d of ``fit``. The
    tail is the slowest mode alone (the position loop's faster transients
    have died out), so this is not biased by the second-order fit's mismatch
    early in the response; a run that ends still swinging is no bias either.
    Overdamped (or too short a tail): the fit's own final value."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    z, wn = fit.damping_ratio, fit.natural_frequency
    if z >= 1.0:
        return fit.final
    s, wd = z * wn, wn * math.sqrt(1.0 - z * z)
    tail = t >= fit.dead_time + skip_periods * 2.0 * math.pi / wd
    if tail.sum() < 20:
        return fit.final
    tt = t[tail] - fit.dead_time
    A = np.column_stack([np.ones(len(tt)), np.exp(-s * tt) * np.cos(wd * tt),
                         np.exp(-s * tt) * np.sin(wd * tt)])
    return float(np.linalg.lstsq(A, y[tail], rcond=None)[0][0])


def settling_time(t, y, final: float, band: float) -> float:
    """Time (from t[0]) after which |y - final| <= band to the end; nan if
    the last sample is outside the band."""
    t = np.asarray(t, float)
    out = np.nonzero(np.abs(np.asarray(y, float) - final) > band)[0]
    if len(out) == 0:
        return 0.0
    if out[-1] == len(t) - 1:
        return float("nan")
    return float(t[out[-1] + 1] - t[0])


def contact_episodes(t, force, level: float = 0.0) -> list[tuple[float, float]]:
    """(start, end) of each interval where force > level (end nan: still in
    contact at the last sample)."""
    t = np.asarray(t, float)
    on = np.asarray(force, float) > level
    episodes = []
    start = None
    for i, c in enumerate(on):
        if c and start is None:
            start = t[i]
        elif not c and start is not None:
            episodes.append((float(start), float(t[i])))
            start = None
    if start is not None:
        episodes.append((float(start), float("nan")))
    return episodes


def bounces(t, force, level: float = 0.0) -> int:
    """Contacts after the first one (the force returned to zero in between)."""
    return max(0, len(contact_episodes(t, force, level)) - 1)
