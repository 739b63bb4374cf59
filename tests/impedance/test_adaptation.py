"""Damping adaptation: the raise at the force threshold, the linear decay to
the holding value, bounces, release; the world model's raise before impact."""

import numpy as np
import pytest

from controller.impedance.adaptation import AdaptationParameters, DampingAdaptation
from v15base.errors import UserError

P = AdaptationParameters(threshold_N=10.0, b_raise=3000.0, b_hold=1000.0, decay_s=1.0,
                         release_N=5.0, release_s=0.5)
DT = 0.01


def run(adaptation, forces, heights=None, t0=0.0):
    heights = np.ones(len(forces)) if heights is None else heights
    return [adaptation.damping(t0 + i * DT, f, h) for i, (f, h) in enumerate(zip(forces, heights))]


def test_threshold_raises_and_decays_linearly():
    a = DampingAdaptation(P)
    forces = [0.0] * 10 + [9.99] * 5 + [20.0] * 200
    b = run(a, forces)
    assert b[:15] == [None] * 15                  # below the threshold: the model's own b
    assert b[15] == 3000.0                        # contact: raised
    t = DT * np.arange(len(forces)) - 15 * DT
    ramp = np.array(b[15:116], float)
    np.testing.assert_allclose(ramp, 3000.0 - 2000.0 * t[15:116], atol=1e-9)
    assert b[-1] == 1000.0 and a.state == "contact" and a.raises == 1


def test_bounce_restarts_the_ramp_and_release_ends_contact():
    a = DampingAdaptation(P)
    forces = [20.0] * 30 + [0.0] * 20 + [20.0] * 10 + [0.0] * 60
    b = run(a, forces)
    assert b[30] < 3000.0 and b[49] is not None   # 0.2 s off the surface: still adapted
    assert b[50] == 3000.0 and a.raises == 2       # contact again: raised again
    assert b[-11] is not None and b[-1] is None    # 0.5 s below release_N: free
    assert a.state == "free"


def test_noise_around_the_threshold_does_not_retrigger():
    a = DampingAdaptation(P)
    forces = [12.0, 9.0, 11.0, 8.0, 10.5, 9.5] * 20   # never below release_N
    run(a, forces)
    assert a.raises == 1


def test_world_model_raises_before_impact():
    p = AdaptationParameters(surface_height=0.50, approach_distance=0.02)
    a = DampingAdaptation(p)
    heights = np.linspace(0.60, 0.49, 120)
    forces = np.where(heights < 0.50, 30.0, 0.0)
    b = run(a, forces, heights)
    above = heights > 0.52 + 1e-12
    assert all(x is None for x, up in zip(b, above) if up)
    first_zone = int(np.argmax(~above))
    contact = int(np.argmax(forces > 0))
    assert all(x == p.b_raise for x in b[first_zone:contact])     # raised before the impact
    assert a.state == "contact"
    # leaving the zone upwards (with its margin) returns to the model's b
    a2 = DampingAdaptation(p)
    b2 = run(a2, [0.0] * 4, [0.515, 0.53, 0.535, 0.545])   # margin: approach_distance
    assert b2[:3] == [3000.0] * 3 and b2[3] is None


@pytest.mark.parametrize("field, value, message", [
    ("threshold_N", 0.0, "threshold_N"), ("b_raise", -1.0, "b_raise"),
    ("decay_s", float("nan"), "decay_s"),
    ("release_N", 20.0, "release_N"), ("surface_height", "x", "surface_height")])
def test_bad_settings_are_refused(field, value, message):
    a = DampingAdaptation(P)
    with pytest.raises(UserError, match=message):
        a.set_parameters(AdaptationParameters(**{field: value}))
    assert a.parameters == P
