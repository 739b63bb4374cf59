"""The JSON metrics of a scenario run (docs/impedance.md, "metrics"):

- step-force, step-position: the tool height of the measured joint angles
  from the event on. ``steady_deflection_m`` = final value minus the mean
  over the half second before the event; a second-order step
  response fitted to it (:func:`experiments.impedance.metrics.fit_step_response`)
  gives ``natural_frequency_hz`` and ``damping_ratio``; the final value is
  fitted to the tail (:func:`~experiments.impedance.metrics.final_value`: a
  lightly damped run may end still swinging); ``settling_s``: from
  the event until the height stays within 2 % of the deflection of its final
  value.
- contact scenarios, from the plant's contact force at 1 ms:
  ``peak_contact_force_N`` (maximum), ``bounces`` (contacts after the
  first), ``settling_s``: from the first contact until the tool stays in
  contact (the last contact lasts to the end) and its height stays within
  1 mm of its final value (mean over the last second); None if the tool is
  not resting on the surface (at least 1 N) at the end. The contact force
  itself does not settle to a band: in contact the arm does not move, the
  force follows the servo driver counts (about 2 N per count) and joint
  stiction, and wanders by several newtons.
"""

from __future__ import annotations

import math

import numpy as np

from experiments.impedance.metrics import (
    bounces,
    contact_episodes,
    final_value,
    fit_step_response,
    settling_time,
)

__all__ = ["SETTLING_BAND", "contact_metrics", "scenario_metrics", "step_metrics"]

SETTLING_BAND = 0.02         # of the step (step responses)
CONTACT_BAND_M = 0.001       # tool height band of the contact scenarios
MIN_CONTACT_N = 1.0          # contact force at the end for "resting on the surface"
FINAL_WINDOW_S = 1.0
BEFORE_WINDOW_S = 0.5


def _clean(v):
    if v is None:
        return None
    if isinstance(v, (int, np.integer)):
        return int(v)
    v = float(v)
    return None if not math.isfinite(v) else round(v, 6)


def step_metrics(t, y, t_event: float) -> dict:
    """Metrics of a step response y(t) whose step comes at t_event."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    before = (t >= t_event - BEFORE_WINDOW_S) & (t < t_event)
    after = t >= t_event
    y0 = float(np.mean(y[before])) if before.any() else float(y[after][0])
    final = float(np.mean(y[t >= t[-1] - FINAL_WINDOW_S]))
    out = {"steady_deflection_m": final - y0}
    if abs(final - y0) > 1e-6:
        fit = fit_step_response(t[after] - t_event, y[after], y0)
        # not the mean of the last second: a lightly damped run may end
        # still swinging
        final = final_value(t[after] - t_event, y[after], fit)
        deflection = final - y0
        out["steady_deflection_m"] = deflection
        out["natural_frequency_hz"] = fit.natural_frequency_hz
        out["damping_ratio"] = fit.damping_ratio
        out["settling_s"] = settling_time(t[after], y[after], final,
                                          SETTLING_BAND * abs(deflection))
    return out


def contact_metrics(t, force, t_z=None, z=None) -> dict:
    """Metrics of a contact force record (N, t in s) and, for the settling
    time, the tool height z at times t_z."""
    t, force = np.asarray(t, float), np.asarray(force, float)
    episodes = contact_episodes(t, force)
    out = {"peak_contact_force_N": float(force.max()) if len(force) else 0.0,
           "bounces": bounces(t, force)}
    if not episodes or not math.isnan(episodes[-1][1]) or force[-1] < MIN_CONTACT_N:
        out["settling_s"] = None          # not resting on the surface at the end
        return out
    first, last = episodes[0][0], episodes[-1][0]
    settled = last
    if z is not None:
        t_z, z = np.asarray(t_z, float), np.asarray(z, float)
        final = float(np.mean(z[t_z >= t_z[-1] - FINAL_WINDOW_S]))
        m = t_z >= first
        settled = max(settled, first + settling_time(t_z[m], z[m], final, CONTACT_BAND_M))
    out["settling_s"] = settled - first
    return out


def scenario_metrics(result) -> dict:
    """The JSON metrics of a :class:`~experiments.impedance.scenarios.ScenarioResult`."""
    if result.surface_height is None:
        m = step_metrics(result.t, result.z, result.t_event)
    else:
        m = contact_metrics(result.contact_t, result.contact_force, result.t, result.z)
    return {k: _clean(v) for k, v in m.items()}
