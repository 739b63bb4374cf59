"""Step force and step position on the emulated robot (lockstep), against
the second-order model m x'' + b x' + k x = F.

Tolerances. The model itself (the desired tool position) is computed
exactly for a force held over each period, so its fitted frequency and
damping ratio must match the model's within the fit's resolution (1 %). The
arm follows the model through the PI loop on the velocity servo: the loop
(zero at K_I/K_P, closed-loop poles at 2.7 and 7.5 rad/s for the ideal
servo, docs/impedance.md) passes the model's 3.2 rad/s with about 12 % gain
and 14 degrees of lag, so a second-order fit of the arm's response gives a
frequency about 1 % low and a damping ratio about 13 % low (the ideal chain
of conftest.py, computed independently, says so). The emulated arm adds
gravity, friction and D/A quantisation: it must match the ideal chain within
5 % in damping ratio and 2 % in frequency, and the model within 20 % and 3 %.
The static deflection is F / k within 1 %: the integral leaves no steady
error beyond stick-slip of a few encoder counts (tens of micrometres), and
the final value is fitted to the response's tail.
"""

import math

import numpy as np
import pytest

from experiments.impedance.metrics import fit_step_response
from .conftest import damping_ratio, ideal_chain, natural_frequency_hz

M, K, F = 20.0, 200.0, 25.0


def after(result, values):
    m = result.t >= result.t_event
    return result.t[m] - result.t_event, np.asarray(values)[m]


def chain_fit(b, force, duration_s=10.0):
    t, _, x_arm = ideal_chain(M, b, K, force, duration_s)
    return fit_step_response(t, x_arm, 0.0)


def test_step_force_b20(scenario):
    r = scenario("step-force", b=20)
    z0 = float(np.mean(r.z[(r.t > r.t_event - 0.5) & (r.t < r.t_event)]))
    assert r.law_start <= 0.011                       # the law runs from the start
    assert abs(z0 - r.z[0]) < 0.003                   # held still with the weight on
    met = r.metrics
    assert met["steady_deflection_m"] == pytest.approx(F / K, rel=0.01)
    assert met["natural_frequency_hz"] == pytest.approx(natural_frequency_hz(M, K), rel=0.03)
    assert met["damping_ratio"] == pytest.approx(damping_ratio(M, 20.0, K), rel=0.20)
    ideal = chain_fit(20.0, F)
    assert met["damping_ratio"] == pytest.approx(ideal.damping_ratio, rel=0.05)
    assert met["natural_frequency_hz"] == pytest.approx(ideal.natural_frequency_hz, rel=0.02)
    # the model's own response: the second-order model
    t, zd = after(r, r.z_desired)
    fit = fit_step_response(t, zd, float(r.z_desired[r.t < r.t_event][-1]))
    assert fit.natural_frequency_hz == pytest.approx(natural_frequency_hz(M, K), rel=0.01)
    assert fit.damping_ratio == pytest.approx(damping_ratio(M, 20.0, K), rel=0.01)
    assert fit.dead_time <= 0.0101
    # the swing stays inside the servo drivers' range (no clipping distorts it)
    assert np.abs(r.servo_counts).max() < 1000


def test_step_force_b130_is_about_critically_damped(scenario):
    r = scenario("step-force", b=130)
    assert damping_ratio(M, 130.0, K) == pytest.approx(1.03, abs=0.01)
    met = r.metrics
    assert met["steady_deflection_m"] == pytest.approx(F / K, rel=0.01)
    t, z = after(r, r.z)
    overshoot = (z.max() - (z[0] + met["steady_deflection_m"])) / (F / K)
    assert overshoot < 0.02                           # the ideal chain: 0.2 %
    t, zd = after(r, r.z_desired)
    assert zd.max() - zd[-100:].mean() < 0.002 * F / K   # the model: none (noise only)
    assert met["settling_s"] < scenario("step-force", b=20).metrics["settling_s"] / 3


def test_step_position_b20(scenario):
    r = scenario("step-position", b=20)
    assert r.law_start == pytest.approx(1.0, abs=0.05)   # after the switch from PI
    assert not r.faults
    met = r.metrics
    assert met["steady_deflection_m"] == pytest.approx(-0.2, rel=0.01)
    assert met["natural_frequency_hz"] == pytest.approx(natural_frequency_hz(M, K), rel=0.03)
    assert met["damping_ratio"] == pytest.approx(damping_ratio(M, 20.0, K), rel=0.20)
    ideal = chain_fit(20.0, -0.2 * K)               # a command step acts as k times it
    assert met["damping_ratio"] == pytest.approx(ideal.damping_ratio, rel=0.05)


def test_step_position_large_damping_is_overdamped(scenario):
    b = 400.0
    r = scenario("step-position", b=b)
    t, z = after(r, r.z)
    final = z[0] + r.metrics["steady_deflection_m"]
    assert z.min() - final > -0.002 * 0.2           # no overshoot beyond the final value
    # the slow pole dominates: its time constant as the model's
    slow = (b - math.sqrt(b * b - 4 * M * K)) / (2 * M)
    fit = fit_step_response(t, z, z[0])
    wn, zeta = fit.natural_frequency, fit.damping_ratio
    assert zeta > 1.0
    assert wn * (zeta - math.sqrt(zeta * zeta - 1.0)) == pytest.approx(slow, rel=0.10)
    assert r.metrics["settling_s"] > scenario("step-position", b=130).metrics["settling_s"]
