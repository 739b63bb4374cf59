"""References of the impedance tests, computed independently of the code
under test: the continuous second-order model m x'' + b x' + k x = F (scipy's
LTI step response) and the ideal chain - that model, sampled with a
zero-order hold, driving the PI law's arithmetic on an ideal velocity servo
(joint speed = counts * K_DAC / K_tach * |T_jj|, docs/controller.md)."""

import math

import numpy as np
import pytest
from scipy import signal

from controller.pi_law import PiGains
from io_emulator.io_parameters import load_io
from robot_model.parameters import load_robot

ROBOT = load_robot("v15")
IO = load_io("v15")     # the hardware's figures: the physics the expectations follow
PERIOD = 0.010
# joint speed per servo count (rad/s); the tool moves along z by J dq, the
# same first-order loop per joint: the Cartesian loop has the same gain
SPEED_PER_COUNT = IO.K_DAC / ROBOT.amplifier.K_tach * abs(ROBOT.drives.motor_to_joint[0][0])
GAINS = PiGains()


def natural_frequency_hz(m, k):
    return math.sqrt(k / m) / (2 * math.pi)


def damping_ratio(m, b, k):
    return b / (2 * math.sqrt(k * m))


def model_step(t, m, b, k, amplitude):
    """x(t) of the model from rest for a step input of ``amplitude`` (a
    force F, or k times a command step) at t = 0."""
    t = np.asarray(t, float)
    if t[0] == 0.0:
        return amplitude * signal.step(signal.lti([1.0], [m, b, k]), T=t)[1]
    grid = np.concatenate([[0.0], t])          # scipy starts the system at T[0]
    _, y = signal.step(signal.lti([1.0], [m, b, k]), T=grid)
    return amplitude * y[1:]


def ideal_chain(m, b, k, force, duration_s):
    """(t, x_model, x_arm) of the ideal chain for a force step at t = 0:
    the model ZOH-discretised at the period, the PI law (K_P, K_I per cycle)
    on a pure integrator of gain SPEED_PER_COUNT * period."""
    A = np.array([[0.0, 1.0], [-k / m, -b / m]])
    B = np.array([[0.0], [1.0 / m]])
    Ad, Bd, *_ = signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), PERIOD, "zoh")
    n = int(round(duration_s / PERIOD))
    s, x, integral = np.zeros(2), 0.0, 0.0
    kp, ki = float(GAINS.K_P[0]), float(GAINS.K_I[0])
    xs_model, xs_arm = [], []
    for _ in range(n):
        xs_arm.append(x)
        s = Ad @ s + Bd[:, 0] * force
        xs_model.append(s[0])
        e = s[0] - x
        integral += e
        x += SPEED_PER_COUNT * PERIOD * round(kp * e + ki * integral)
    return np.arange(n) * PERIOD, np.array(xs_model), np.array(xs_arm)


@pytest.fixture(scope="module")
def scenario():
    """scenario(name, **params) -> ScenarioResult, each distinct run once per module."""
    from experiments.impedance.scenarios import simulate

    cache = {}

    def run(name, **params):
        key = (name, tuple(sorted((k, float(v) if type(v) is int else v)
                                  for k, v in params.items())))
        if key not in cache:
            cache[key] = simulate(name, params)
        return cache[key]

    return run
