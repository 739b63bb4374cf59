"""PI tracking on the emulated robot (lockstep, real FMU), against the ideal
velocity-servo model: with a stiff amplifier velocity loop the joint speed is
servo counts * K_DAC / K_tach * |T_jj|, so per cycle q += g * counts with
g = that speed times the period."""

import math

import numpy as np
import pytest

from controller import signals as S
from controller.pi_law import PiLaw
from .conftest import COUNT, Q_START, SPEED_PER_COUNT

PERIOD = 0.010


def ideal_tracking(setpoints, q0):
    """The PI law on the ideal velocity servo (per joint a discrete integrator,
    no gravity, no friction): joint angles at the cycle times."""
    law, q, out = PiLaw(np.eye(3)), np.array(q0, dtype=float), []
    g = SPEED_PER_COUNT * PERIOD
    for sp in setpoints:
        out.append(q.copy())
        q = q + g * law.update(sp, q)
    return np.array(out)


def ideal_response(j, target, q0, n):
    sp = np.zeros((n, 3))
    sp[:, j] = target
    return ideal_tracking(sp, [q0 if k == j else 0.0 for k in range(3)])[:, j]


def metrics(y, t):
    """63 % rise time, overshoot and 2 % settling time of a unit step response."""
    t63 = t[np.argmax(y >= 0.632)]
    outside = np.where(np.abs(y - 1.0) > 0.02)[0]
    return t63, y.max() - 1.0, t[outside[-1] + 1] if len(outside) else 0.0


@pytest.mark.parametrize("joint", [0, 1, 2])
def test_step_matches_velocity_servo_model(runner, joint):
    dq = np.zeros(3)
    dq[joint] = 0.05                         # 250 counts: inside the clip
    # the bare loop's step response: CPU_2's step guard off (a bench characterisation)
    rec = runner(step_guard=False).run(S.step(Q_START, dq, 350, at=50))
    y = (rec.q_true[50:, joint] - Q_START[joint]) / 0.05
    t = rec.t[50:] - rec.t[50]
    t63, overshoot, settle = metrics(y, t)
    i63, iover, isettle = metrics((ideal_response(joint, 0.05, 0.0, len(t))) / 0.05, t)
    assert t63 == pytest.approx(i63, abs=0.015)
    assert overshoot == pytest.approx(iover, abs=0.03)
    assert settle <= isettle + 0.2
    # steady state: the integral removes the error down to a few encoder
    # counts; what is left is stick-slip near rest (breaking the Coulomb
    # friction takes about 2 servo counts, which only the integral supplies)
    err = rec.setpoint[-50:, joint] - rec.q_measured[-50:, joint]
    assert np.abs(err).max() <= 5 * COUNT
    # the other joints keep their posture
    others = [k for k in range(3) if k != joint]
    assert np.abs(rec.q_true[:, others] - Q_START[others]).max() < 0.003


@pytest.mark.parametrize("joint, velocity", [(0, 0.3), (1, -0.2), (2, 0.2)])
def test_ramp_following_error_decays(runner, joint, velocity):
    v = np.zeros(3)
    v[joint] = velocity
    rec = runner().run(S.ramp(Q_START, v, 500, at=50))
    err = rec.setpoint[:, joint] - rec.q_measured[:, joint]
    p_lag = abs(velocity) / (5000 * SPEED_PER_COUNT[joint])     # lag of P alone
    early = np.abs(err[55:80]).max()
    late = np.abs(err[-50:]).max()
    assert early == pytest.approx(p_lag, rel=0.3)                # P dominates at first
    assert late < 0.1 * p_lag                                    # the integral takes it out


def test_sinewave_of_the_original_planner(runner):
    """Per-joint centre, amplitude, frequency and phase; centres chosen so the
    wave starts at the start posture. Stated error: within the lag of the P
    term alone at the wave's peak speed (A 2 pi f / (K_P * speed per count))."""
    amp = np.array([0.3, 0.15, 0.2])
    freq = np.array([0.25, 0.2, 0.4])
    phase = np.array([0.0, math.pi / 2, math.pi / 4])
    centre = Q_START - amp * np.sin(phase)
    sp = S.sinewave(centre, amp, freq, phase, n=800)
    rec = runner().run(sp)
    err = np.abs(rec.setpoint - rec.q_measured)[100:]
    bound = amp * 2 * math.pi * freq / (5000 * SPEED_PER_COUNT)
    assert np.all(err.max(axis=0) <= bound)
    # the response's swing is the ideal loop's (the PI's resonance lifts it
    # a few per cent above the commanded one at these frequencies)
    ideal = ideal_tracking(sp, Q_START)
    span = np.ptp(rec.q_true[100:], axis=0)
    np.testing.assert_allclose(span, np.ptp(ideal[100:], axis=0), rtol=0.02)
    assert np.all(span > 2 * amp)


def test_clipping_at_1000_and_saturated_speed(runner):
    """A 1.2 rad step on joint 1 and -0.6 rad on joint 3: the drivers sit at
    +1000 / -1000, never beyond, and the joints move at the speed the
    amplifier's velocity loop gives for 1000 counts."""
    rec = runner(step_guard=False).run(S.step(Q_START, [1.2, 0.0, -0.6], 250, at=10))
    c = rec.servo_counts
    # joint 3 turns opposite to its motor: a negative joint step is +1000 on driver 3
    assert c[:, 0].max() == 1000 and c[:, 2].max() == 1000
    assert np.abs(c).max() == 1000
    sat = np.where(c[:, 0] == 1000)[0]
    mid = sat[len(sat) // 4: 3 * len(sat) // 4]
    speed = np.diff(rec.q_true[:, 0])[mid] / PERIOD
    np.testing.assert_allclose(speed, 1000 * SPEED_PER_COUNT[0], rtol=0.02)
    assert rec.q_true[-1, 0] == pytest.approx(Q_START[0] + 1.2, abs=0.002)


def test_rollover_of_the_16_bit_counters_while_moving(runner):
    """Joint 1 travels 2.4 rad (about 153000 counts: the card's counter wraps
    at least twice); the measured angle stays with the true one."""
    rec = runner().run(S.ramp(Q_START, [-1.2, 0, 0], 260, at=10, until=210))
    travel = abs(rec.q_true[-1, 0] - rec.q_true[0, 0]) / COUNT
    assert travel > 2 * 65536
    assert np.abs(rec.q_measured - rec.q_true).max() <= 1.01 * COUNT
