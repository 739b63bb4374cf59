"""Position inverse kinematics: exact where the arm reaches, bounded near
and at the stretched-arm singularity (joint 3 at 0), within the joint range."""

import numpy as np
import pytest

from controller.impedance.inverse_kinematics import PositionIK
from v15base.errors import UserError
from .conftest import ROBOT

Q_WORK = np.array([0.7853, -0.7853, -1.0])
LO, HI = np.array(ROBOT.postures["joint_min"]), np.array(ROBOT.postures["joint_max"])


@pytest.fixture(scope="module")
def ik():
    return PositionIK.for_robot("v15")


def singular_direction(ik, q):
    U, s, _ = np.linalg.svd(ik.arm.tip_jacobian(q))
    return U[:, -1], s[-1]


def test_reachable_targets_are_met_exactly(ik):
    rng = np.random.default_rng(3)
    x0 = ik.arm.tip_position(Q_WORK)
    for _ in range(20):
        x = x0 + rng.uniform(-0.15, 0.15, 3)
        q = ik.solve(x, Q_WORK)
        assert np.linalg.norm(ik.arm.tip_position(q) - x) < 1e-9
        assert ik.residual < 1e-9


def test_warm_start_tracks_a_moving_target_in_one_or_two_iterations():
    ik = PositionIK.for_robot("v15", iterations=2)
    q = Q_WORK.copy()
    x0 = ik.arm.tip_position(q)
    for i in range(1, 101):                    # 5 mm per period, 0.5 m/s
        x = x0 + np.array([0.0, 0.0, -0.005 * i])
        q = ik.solve(x, q)
        assert ik.residual < 1e-7


def test_at_the_singular_posture_steps_stay_bounded(ik):
    q_s = np.array([0.7853, -0.7853, 0.0])       # arm stretched: J loses rank
    u, s = singular_direction(ik, q_s)
    assert s < 1e-12
    x = ik.arm.tip_position(q_s)
    out = x + 0.05 * u * np.sign(u @ x)          # beyond the reach
    q = ik.solve(out, q_s)
    assert np.all(np.isfinite(q))
    assert np.abs(q - q_s).max() <= ik.max_step * ik.iterations
    assert ik.residual == pytest.approx(0.05, abs=1e-3)      # nearest it can get
    # a target the stretched arm can reach by turning joints 1 and 2 is met
    # (to 10 um: the radial part of each straight step has no gradient there)
    other = ik.arm.tip_position(q_s + [0.02, 0.01, 0.0])
    q = ik.solve(other, q_s)
    assert ik.residual < 1e-5


def test_near_the_singular_posture_damping_bounds_the_step(ik):
    q_n = np.array([0.7853, -0.7853, -0.01])
    u, s = singular_direction(ik, q_n)
    assert s < ik.sigma_min                      # inside the damped region
    x = ik.arm.tip_position(q_n)
    target = x - 0.01 * u * np.sign(u @ x)       # 1 cm towards the base: reachable
    plain = np.linalg.solve(ik.arm.tip_jacobian(q_n), target - x)
    one = PositionIK.for_robot("v15", iterations=1).solve(target, q_n)
    # an undamped Newton step would be far larger than the damped one
    assert np.abs(one - q_n).max() < 0.5 * np.abs(plain).max()
    q = ik.solve(target, q_n)
    assert ik.residual < 0.01                    # it does get closer
    assert np.all(np.isfinite(q))


def test_results_respect_the_joint_range(ik):
    x = ik.arm.tip_position(Q_WORK) + np.array([0.0, 0.0, 3.0])     # far above the reach
    q = ik.solve(x, Q_WORK)
    assert np.all(q >= LO) and np.all(q <= HI)
    assert ik.residual > 1.0


@pytest.mark.parametrize("option", ["sigma_min", "damping_max", "max_step", "tolerance"])
def test_bad_options_are_refused(option):
    with pytest.raises(UserError, match=option):
        PositionIK.for_robot("v15", **{option: -1.0})
