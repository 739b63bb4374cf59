"""PI law: the arithmetic of software.md against hand-computed values, the
clip, anti-windup, directions and coupling, bumpless reset, run-time gains."""

import numpy as np
import pytest

from controller.law import make_law
from controller.law_protocol import ControllerLaw, HoldState
from controller.pi_law import PiGains, PiLaw, servo_direction_matrix
from v15base.errors import UserError

IDENTITY = np.eye(3)


def test_proportional_and_integral_per_cycle():
    law = PiLaw(IDENTITY)
    # round numbers: e = 0.01 rad -> K_P e = 50, the integral grows by e each cycle
    outs = [law.update([0.01, 0.0, 0.0], [0.0, 0.0, 0.0])[0] for _ in range(3)]
    assert outs == [50 + 1, 50 + 2, 50 + 3]


def test_time_integral_uses_period():
    law = PiLaw(IDENTITY, PiGains(K_I=[1000.0] * 3, integral="time", period=0.01))
    outs = [law.update([0.01, 0.0, 0.0], [0.0, 0.0, 0.0])[0] for _ in range(2)]
    assert outs == [50 + round(1000 * 0.01 * 0.01), 50 + round(1000 * 0.02 * 0.01)]


def test_output_is_integer_clipped_to_limit():
    law = PiLaw(IDENTITY)
    out = law.update([1.0, -1.0, 0.0001], [0.0, 0.0, 0.0])
    assert out.dtype == np.int64
    assert out.tolist() == [1000, -1000, 1]   # 0.0001 * 5000 + 0.0001 * 100 = 0.51 -> 1


def test_anti_windup_holds_integral_while_clipped_and_resumes():
    law = PiLaw(IDENTITY)
    for _ in range(50):
        law.update([1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert law.integral[0] == 0.0               # never grew while pushing into the clip
    # error reversed: the output leaves the clip and the integral moves again
    law.update([0.0, 0.0, 0.0], [0.01, 0.0, 0.0])
    assert law.integral[0] == pytest.approx(-0.01)


def _step_peak(law, q0, target, gain=2e-5, cycles=3000):
    """A discrete velocity-servo joint (angle += gain * counts per cycle)."""
    q, peak = q0, q0
    for _ in range(cycles):
        q += gain * law.update([target, 0, 0], [q, 0, 0])[0]
        peak = max(peak, q)
    return q, peak


def test_no_windup_overshoot_after_step_beyond_clip():
    """A 0.5 rad step (clipped for most of the way) overshoots no more than a
    step that starts right at the clip edge (limit / K_P = 0.2 rad): nothing
    was integrated while the drive was saturated. Plain clipping without
    conditional integration overshoots several times more."""
    q, peak_big = _step_peak(PiLaw(IDENTITY), 0.0, 0.5)
    assert q == pytest.approx(0.5, abs=1e-4)
    _, peak_edge = _step_peak(PiLaw(IDENTITY), 0.5 - 1000 / 5000, 0.5)
    assert peak_big - 0.5 == pytest.approx(peak_edge - 0.5, rel=0.05)
    q, integral, peak_naive = 0.0, 0.0, 0.0
    for _ in range(3000):
        e = 0.5 - q
        integral += e
        q += 2e-5 * np.clip(round(5000 * e + 100 * integral), -1000, 1000)
        peak_naive = max(peak_naive, q)
    assert peak_naive - 0.5 > 3 * (peak_big - 0.5)


def test_v15_directions_and_coupling():
    law = PiLaw.for_robot("v15")
    # joint 2's motor turns opposite to its link: a positive joint-2 error
    # asks for negative counts on driver 2 and, through the coupling, drives
    # motor 3 to cancel the 1/100 leak of joint 2 into joint 3
    out = law.update([0.0, 0.1, 0.0], [0.0, 0.0, 0.0])
    assert out[1] < 0
    assert out[2] == pytest.approx(-0.01 * out[1], abs=1)
    # servo direction matrix inverts the transmission up to the diagonal scale
    T = np.array([[0.01, 0, 0], [0, -0.01, 0], [0, -0.0001, -0.01]])
    D = servo_direction_matrix(T)
    np.testing.assert_allclose(T @ D, np.diag(np.abs(np.diag(T))), atol=1e-15)


def test_bumpless_reset_reproduces_output():
    law = PiLaw.for_robot("v15")
    law.reset(HoldState(q=[0.0, 0.0, 0.0], servo_counts=[120, -35, 7]))
    assert law.update([0.2, -0.3, 0.1], [0.2, -0.3, 0.1]).tolist() == [120, -35, 7]
    law.reset()
    assert law.update([0.0] * 3, [0.0] * 3).tolist() == [0, 0, 0]


def test_gain_change_effective_next_update_and_bad_gains_change_nothing():
    law = PiLaw(IDENTITY)
    assert law.update([0.01, 0, 0], [0, 0, 0])[0] == 51
    law.set_parameters(PiGains(K_P=[10000.0] * 3))
    assert law.update([0.01, 0, 0], [0, 0, 0])[0] == 100 + 2
    for bad, word in ((PiGains(K_P=[-1.0, 0, 0]), "K_P"), (PiGains(K_I=[1, 2]), "K_I"),
                      (PiGains(period=0.5), "period"), (PiGains(limit=1.5), "limit"),
                      (PiGains(integral="trapezoid"), "integral")):
        with pytest.raises(UserError, match=word):
            law.set_parameters(bad)
    assert law.gains.K_P.tolist() == [10000.0] * 3


def test_pi_is_a_controller_law_made_by_name():
    law = make_law("pi", "v15")
    assert isinstance(law, ControllerLaw)
    assert law.period == pytest.approx(0.010)
    with pytest.raises(UserError, match="unknown controller"):
        make_law("fuzzy")
