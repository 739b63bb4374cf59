"""Switch controller and change controller parameters on the running cycle."""

import numpy as np
import pytest

from controller.control_cycle import period_bounds_ms
from controller.pi_law import PiGains, PiLaw
from .conftest import COUNT, Q_START
from v15base.errors import UserError


class ColdStartPi(PiLaw):
    """A PI law that ignores the hold state (no bumpless start)."""

    def reset(self, state=None):
        super().reset(None)


def hold_and_switch(runner, new_law):
    run = runner()
    run.run(np.tile(Q_START, (300, 1)))                  # joint 2's integral holds the arm
    before = run.cycle.servo_counts.copy()
    run.cycle.request_switch(new_law)
    rec = run.run(np.tile(Q_START, (150, 1)))
    return run, before, rec


def test_switch_holds_the_arm_without_a_jump(runner):
    run, before, rec = hold_and_switch(
        runner, PiLaw.for_robot("v15", PiGains(K_P=[4000.0] * 3, K_I=[80.0] * 3)))
    assert run.cycle.law.gains.K_P[0] == 4000.0
    assert before[1] != 0                                # gravity is being held
    # the new law's first outputs continue the old one's
    assert np.abs(rec.servo_counts[:10] - before).max() <= 1
    assert np.abs(rec.q_true - rec.q_true[0]).max() <= 2 * COUNT
    dialogue = [m.text for m in rec.messages if m.channel == "dialogue"]
    assert any("holding the arm" in t for t in dialogue)
    assert dialogue[-1] == "controller switched to pi"


def test_switch_without_bumpless_start_would_sag(runner):
    """The same switch to a law that starts cold: joint 2 drops under gravity
    until its integral is rebuilt (shows what the test above guards against)."""
    _, before, rec = hold_and_switch(runner, ColdStartPi.for_robot("v15"))
    assert np.abs(rec.q_true[:, 1] - rec.q_true[0, 1]).max() > 20 * COUNT


def test_switch_request_during_motion_holds_measured_angles(runner):
    run = runner()
    sp = np.tile(Q_START, (200, 1))
    sp[:, 0] += np.linspace(0, 0.3, 200)
    calls = []

    def on_cycle(r, k):
        if k == 100:
            r.cycle.request_switch(PiLaw.for_robot("v15"))
            calls.append(k)

    rec = run.run(sp, on_cycle=on_cycle)
    # during the hold cycles the setpoint is the angle measured at the request
    np.testing.assert_allclose(rec.setpoint[100:102], np.tile(rec.q_measured[100], (2, 1)))
    assert not rec.fresh[100:102].any()
    assert rec.fresh[103:].all()


def test_gain_change_takes_effect_next_cycle(runner):
    """With K_I = 0 the output is round(D K_P e) exactly: K_P 5000 up to the
    request, 8000 from the next cycle on."""
    p_only = PiGains(K_P=[5000.0] * 3, K_I=[0.0] * 3)
    run = runner(law=PiLaw.for_robot("v15", p_only))
    D = run.cycle.law.direction

    def on_cycle(r, k):
        if k == 60:
            r.cycle.request_parameters(PiGains(K_P=[8000.0] * 3, K_I=[0.0] * 3))

    sp = np.tile(Q_START, (100, 1))
    sp[:, 0] += 0.01
    rec = run.run(sp, on_cycle=on_cycle)
    e = rec.setpoint - rec.q_measured
    expect = np.where(np.arange(100)[:, None] < 60, 5000.0, 8000.0) * e
    expect = np.clip(np.rint(expect @ D.T), -1000, 1000)
    np.testing.assert_array_equal(rec.servo_counts, expect)


def test_period_change_and_bad_parameters(runner):
    run = runner()
    run.run(None, 0.1)
    lo, hi = period_bounds_ms("v15")
    for bad, word in ((PiGains(K_P=[-5.0] * 3), "K_P"), (PiGains(period=(hi + 1) / 1000), "watchdog"),
                      (PiGains(period=0.0125), "whole milliseconds")):
        with pytest.raises(UserError, match=word):
            run.cycle.request_parameters(bad)
    assert run.cycle.period_ms == 10 and run.cycle.law.gains.K_P[0] == 5000.0
    limit_10 = run.cycle.jump_limit
    run.cycle.request_parameters(PiGains(period=0.005))
    rec = run.run(None, 0.1)
    np.testing.assert_allclose(np.diff(rec.t), 0.005)
    assert run.cycle.jump_limit == pytest.approx(limit_10 / 2, abs=1)
    assert np.abs(rec.q_true - Q_START).max() < 0.002


def test_bad_switch_refused(runner):
    run = runner()
    with pytest.raises(UserError, match="not a controller law"):
        run.cycle.request_switch(object())
    with pytest.raises(UserError, match="period"):
        run.cycle.request_switch(PiLaw.for_robot("v15", PiGains(period=0.005)))
