"""Inverse-dynamics energy against analytic cases and energy balances."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from robot_model.parameters import load_robot
from robot_model.pinocchio_model import PinocchioArm
from planner.drive_model import DriveModel
from planner.energy_inverse import InverseDynamicsModel
from planner.splines import c2_cubic
from planner.trajectory import TimeDomainTrajectory


def without(robot, gravity=True, friction=True):
    """The robot with gravity and/or friction removed."""
    changes = {}
    if gravity:
        changes["gravity"] = np.zeros(3)
    if friction:
        z = np.zeros(3)
        changes["friction"] = dataclasses.replace(
            robot.friction, tau_mu=z, K_f=z, K_f2=z, improved_tau_mu=z, improved_K_f=z,
            improved_K_f2=z)
    return dataclasses.replace(robot, **changes)


def cubic_move(q0, q1, T):
    return TimeDomainTrajectory(c2_cubic([0, 1], [q0, q1]), T)


@pytest.mark.parametrize("name", ["v15", "three-link"])
def test_copper_loss_of_a_cubic_rest_to_rest_move(name):
    # joint 1 alone, gravity and friction free: joint inertia J constant,
    # copper loss = 12 R J^2 dtheta^2 / (K^2 T^3), K = K_m / n (joint side)
    robot = without(load_robot(name))
    q0 = np.array([0.0, -0.5, 0.4])
    dtheta, T = 1.2, 4.0
    traj = cubic_move(q0, q0 + [dtheta, 0, 0], T)
    model = InverseDynamicsModel(robot, samples=4001)
    r = model.evaluate(traj)
    n = robot.drives.motor_to_joint[0, 0]
    J = PinocchioArm(robot).mass_matrix(q0)[0, 0] + robot.drives.J_a[0] / n**2
    K = robot.drives.K_m[0] / n
    R = robot.drives.R_a[0] + robot.drives.R_Tr[0]
    expected = 12 * R * J**2 * dtheta**2 / (K**2 * T**3)
    assert r.figures["copper_per_joint_J"][0] == pytest.approx(expected, rel=1e-5)


def test_pwm_energy_balance_with_gravity_and_friction():
    # net supply energy = copper + friction work + change of potential energy
    robot = load_robot("v15")
    q0, q1 = np.array([0.7853, -0.7853, -0.524]), np.array([-0.5, -1.3, -0.2])
    traj = cubic_move(q0, q1, 5.0)
    model = InverseDynamicsModel(robot, samples=20001)
    r = model.evaluate(traj)
    s = traj.sample(np.linspace(0, 5.0, 20001))
    omega = s.qd @ np.linalg.inv(robot.drives.motor_to_joint).T
    friction = np.trapezoid((robot.friction.torque(omega) * omega).sum(axis=1), s.t)
    arm = PinocchioArm(robot)
    dV = arm.potential_energy(q1) - arm.potential_energy(q0)
    assert r.figures["net_J"] == pytest.approx(r.figures["copper_J"] + friction + dV, rel=1e-6)
    assert r.energy_J >= r.figures["net_J"]


def test_positive_part_ignores_returned_energy():
    # friction-free horizontal move: the drive returns energy while braking
    robot = without(load_robot("v15"))
    traj = cubic_move([0.0, -0.5, 0.4], [2.0, -0.5, 0.4], 2.0)
    r = InverseDynamicsModel(robot, samples=2001).evaluate(traj)
    assert r.figures["net_J"] == pytest.approx(r.figures["copper_J"], rel=1e-6)
    assert r.energy_J > r.figures["net_J"] * 1.05


def test_linear_amplifier_draws_supply_voltage_times_current():
    robot = load_robot("three-link")
    dm = DriveModel(robot)
    qd = np.array([[0.1, -0.2, 0.0]])
    tau = np.array([[50.0, -80.0, 10.0]])
    run = dm.run(np.array([0.0]), qd, np.zeros((1, 3)), tau)
    i = run.current[0]
    omega = qd[0] / 0.01
    np.testing.assert_allclose(run.power[0], 24.0 * np.abs(i) + 0.4 * omega * i, rtol=1e-12)
    # motor torque = T^T tau + friction (tau_mu = 0.1 N m against the motion)
    np.testing.assert_allclose(run.torque[0], 0.01 * tau[0] + 0.1 * np.sign(omega), rtol=1e-12)


def test_batched_rnea_equals_pinocchio_per_sample():
    model = InverseDynamicsModel("v15")
    rng = np.random.default_rng(3)
    q, qd, qdd = (rng.uniform(-1, 1, (25, 3)) for _ in range(3))
    arm = model.arm
    ref = np.array([pin.rnea(arm.model, arm.data, q[k], qd[k], qdd[k]) for k in range(25)])
    np.testing.assert_allclose(model.joint_torques(q, qd, qdd), ref, rtol=1e-12, atol=1e-12)


def test_torque_limit_decides_admissibility():
    model = InverseDynamicsModel("three-link")
    slow = model.evaluate(cubic_move([0, 0, 0], [0.8, 0.8, -0.8], 10.0))
    fast = model.evaluate(cubic_move([0, 0, 0], [0.8, 0.8, -0.8], 0.5))
    assert slow.admissible and slow.quantity == "torque" and slow.peak < 5.0
    assert not fast.admissible and fast.peak > 5.0 and "limit" in fast.reason


def test_v15_limits_the_armature_current():
    model = InverseDynamicsModel("v15")
    r = model.evaluate(cubic_move([0.7853, -0.7853, -0.524], [-2.356, -0.7853, -0.524], 20.0))
    assert r.quantity == "current" and r.limit == 18.2 and r.peak_key == "peak_current_A"
    assert r.peak == pytest.approx(r.figures["peak_current_A"])
