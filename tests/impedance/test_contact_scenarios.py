"""Free space to hard contact (impedance.md): the tool approaches a table
gap_m below it, commanded depth_m below the surface; the surface is the
plant's (1e5 N/m, 500 N s/m), the contact force the plant's at 1 ms.

Physics checked: the approach in free space is the model's step response
(time of first contact as the model predicts, within the arm's tracking
lag); at rest on the surface the model is in equilibrium with the contact
force, F = k (surface - command) = 20 N; b = 500 bounces on the surface with
a large initial spike, b = 1000 bounces once or twice and stays, larger b or
a compliant pad does not bounce, adaptation settles, the world model removes
the bounce and lowers the impact force.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from experiments.impedance.metrics import contact_episodes
from .conftest import model_step

M, K = 20.0, 200.0
GAP, DEPTH = 0.05, 0.10
STEADY = K * DEPTH                       # N, the model's equilibrium force on the surface


def first_contact_model(b):
    """Time after the command step at which the model reaches the surface."""
    frac = lambda t: model_step([t], M, b, K, K)[0] - GAP / (GAP + DEPTH)  # noqa: E731
    return brentq(frac, 1e-3, 60.0)


def final_force(r, window_s=2.0):
    return float(np.mean(r.contact_force[r.contact_t >= r.contact_t[-1] - window_s]))


@pytest.mark.parametrize("b", [500.0, 1000.0, 2000.0])
def test_free_approach_is_the_models_step_response(scenario, b):
    r = scenario("table-contact", b=b)
    first = contact_episodes(r.contact_t, r.contact_force)[0][0] - r.t_event
    # the PI loop follows the model's slow approach within a few mm (type 2
    # loop: no steady ramp error), i.e. well within 0.1 s at these speeds
    assert first == pytest.approx(first_contact_model(b), abs=0.1)


def test_b500_bounces_with_a_large_spike(scenario):
    r = scenario("table-contact", b=500)
    met = r.metrics
    assert met["bounces"] >= 5                   # it keeps bouncing
    assert met["settling_s"] is None
    assert met["peak_contact_force_N"] > 3 * STEADY
    # between impacts the force is zero: the tool leaves the surface
    ep = contact_episodes(r.contact_t, r.contact_force)
    gaps = [b[0] - a[1] for a, b in zip(ep, ep[1:])]
    assert min(gaps) > 0.0


def test_larger_damping_settles_into_contact(scenario):
    r1000, r2000 = scenario("table-contact", b=1000), scenario("table-contact", b=2000)
    assert 1 <= r1000.metrics["bounces"] <= 3    # a couple of bounces, then it stays
    assert r1000.metrics["settling_s"] is not None
    assert r2000.metrics["bounces"] == 0 and r2000.metrics["settling_s"] is not None
    p500 = scenario("table-contact", b=500).metrics["peak_contact_force_N"]
    assert r2000.metrics["peak_contact_force_N"] < r1000.metrics["peak_contact_force_N"] < p500
    # at rest on the surface the model holds F = k (surface - command); the
    # arm's force wanders around it by the servo driver's counts and joint
    # stiction (about 2 N per count, a stiction band of about 2.3 counts)
    for r in (r1000, r2000):
        assert final_force(r) == pytest.approx(STEADY, abs=0.25 * STEADY)
        at_rest = r.t > r.t[-1] - 2.0
        assert np.all(np.abs(r.z[at_rest] - r.surface_height) < 0.001)


def test_pad_removes_the_bounce(scenario):
    hard, pad = scenario("table-contact", b=500), scenario("padded-contact", b=500)
    assert pad.settings["pad_thickness"] == 0.01
    assert pad.metrics["bounces"] == 0 and pad.metrics["settling_s"] is not None
    assert pad.metrics["peak_contact_force_N"] < 0.5 * hard.metrics["peak_contact_force_N"]
    # resting on the pad: compressed by about F / k_pad (5e3 N/m), not through it
    assert final_force(pad) == pytest.approx(STEADY, abs=0.25 * STEADY)
    z_rest = float(np.mean(pad.z[pad.t > pad.t[-1] - 1.0]))
    assert 0.0 < z_rest - pad.surface_height < 0.01


def test_adaptation_settles_and_the_world_model_removes_the_bounce(scenario):
    hard = scenario("table-contact", b=500)
    adaptive = scenario("adaptive-contact")
    world = scenario("adaptive-contact", world_model=True)
    assert adaptive.parameters.adaptation.b_raise == 3000.0
    assert adaptive.parameters.adaptation.threshold_N == 10.0
    assert adaptive.metrics["bounces"] < hard.metrics["bounces"]
    assert adaptive.metrics["settling_s"] is not None
    # b rose to 3000 at the threshold and came down linearly to b_hold
    b = adaptive.b_z[~np.isnan(adaptive.b_z)]
    assert b.max() == pytest.approx(3000.0, rel=0.02) and b[-1] == 1000.0
    assert world.metrics["bounces"] == 0 and world.metrics["settling_s"] is not None
    assert world.metrics["peak_contact_force_N"] < 0.5 * adaptive.metrics["peak_contact_force_N"]
    assert world.metrics["peak_contact_force_N"] < 1.5 * STEADY
    # raised before the impact: at the first contact b was already b_raise
    first = contact_episodes(world.contact_t, world.contact_force)[0][0]
    i = int(np.searchsorted(world.t, first)) - 1
    assert world.b_z[i] == 3000.0
    assert math.isclose(world.parameters.adaptation.surface_height, world.surface_height)
