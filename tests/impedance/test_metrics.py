"""The metric extraction on synthetic responses whose parameters are known
(scipy's LTI step responses, not the fit's own formula)."""

import math

import numpy as np
import pytest

from experiments.impedance.metrics import (bounces, contact_episodes, final_value, fit_step_response,
                                          settling_time)
from .conftest import model_step


@pytest.mark.parametrize("m, b, k", [(20.0, 20.0, 200.0), (20.0, 126.5, 200.0),
                                     (20.0, 130.0, 200.0), (20.0, 400.0, 200.0),
                                     (5.0, 10.0, 500.0)])
def test_fit_recovers_frequency_and_damping(m, b, k):
    t = np.arange(0.0, 12.0, 0.01)
    delay = 0.05                                  # 5 samples
    y = 0.3 + np.concatenate([np.zeros(5), model_step(t[:-5], m, b, k, 25.0)])
    y += np.random.default_rng(0).normal(scale=1e-4, size=len(t))
    fit = fit_step_response(t, y, 0.3)
    zeta = b / (2 * math.sqrt(k * m))
    if zeta < 2.0:
        assert fit.natural_frequency == pytest.approx(math.sqrt(k / m), rel=0.01)
        assert fit.damping_ratio == pytest.approx(zeta, rel=0.02)
    else:   # heavily overdamped: the slow pole is what the data determine
        slow = (b - math.sqrt(b * b - 4 * m * k)) / (2 * m)
        wn, z = fit.natural_frequency, fit.damping_ratio
        assert wn * (z - math.sqrt(z * z - 1.0)) == pytest.approx(slow, rel=0.02)
    assert fit.dead_time == pytest.approx(delay, abs=0.012)


def test_final_value_of_a_run_that_ends_swinging():
    m, b, k = 20.0, 20.0, 200.0
    t = np.arange(0.0, 7.0, 0.01)                 # ends mid-swing, 1.5 % amplitude left
    y = model_step(t, m, b, k, 25.0)
    fit = fit_step_response(t, y, 0.0)
    assert abs(float(np.mean(y[-100:])) - 25.0 / k) > 1e-3       # a plain mean is off
    assert final_value(t, y, fit) == pytest.approx(25.0 / k, rel=1e-3)


def test_settling_time_of_a_first_order_decay():
    t = np.arange(0.0, 10.0, 0.001)
    y = 1.0 - np.exp(-t / 0.5)
    assert settling_time(t, y, 1.0, 0.02) == pytest.approx(0.5 * math.log(50.0), abs=0.002)
    assert math.isnan(settling_time(t, y, 2.0, 0.02))             # never gets there


def test_contact_episodes_and_bounces():
    t = np.arange(10) * 0.001
    f = np.array([0, 5, 9, 0, 0, 3, 0, 7, 8, 6], float)
    ep = contact_episodes(t, f)
    assert [e[0] for e in ep] == [0.001, 0.005, 0.007]
    assert ep[0][1] == 0.003 and math.isnan(ep[-1][1])
    assert bounces(t, f) == 2 and bounces(t, np.zeros(10)) == 0
