"""Counts -> joint angles: the io.md scale, home offsets, directions and the
joint 2 / 3 coupling, checked against the plant's own transmission."""

import math

import numpy as np
import pytest

from controller.joint_angles import JointAngles
from robot_model.parameters import load_robot


def test_count_scale_is_io_md_figure():
    conv = JointAngles.for_robot("v15")
    np.testing.assert_allclose(conv.count_angle, 5.0e-6 * math.pi, rtol=1e-12)


def test_directions_and_coupling():
    conv = JointAngles.for_robot("v15")
    conv.set_posture([0.0, 0.0, 0.0], [0, 0, 0])
    k = 5.0e-6 * math.pi
    np.testing.assert_allclose(conv.angles([1000, 0, 0]), [1000 * k, 0, 0])
    # joint 2 turns opposite to its motor; joint 3 collects 1/100 of joint 2's rotation
    q = conv.angles([0, 1000, 0])
    assert q[1] == pytest.approx(-1000 * k)
    assert q[2] == pytest.approx(q[1] / 100)
    np.testing.assert_allclose(conv.angles([0, 0, 1000]), [0, 0, -1000 * k])


def test_home_offset_per_joint_and_round_trip():
    conv = JointAngles.for_robot("v15")
    conv.set_home(0, 0.5, [100, 0, 0])
    assert conv.angles([100, 0, 0])[0] == pytest.approx(0.5)
    assert conv.homed == [True, False, False]
    conv.set_home(2, -0.3, [100, 2000, 7])
    assert conv.angles([100, 2000, 7])[2] == pytest.approx(-0.3)
    assert not conv.all_homed
    c = conv.counts([0.1, 0.2, 0.3])
    np.testing.assert_allclose(conv.angles(c), [0.1, 0.2, 0.3], atol=1e-12)


def test_matches_plant_transmission():
    """Counts taken from motor angles (as the encoders do) give back the
    joint angles q = motor_to_joint @ motor_angle of robots.toml."""
    robot = load_robot("v15")
    T = robot.drives.motor_to_joint
    conv = JointAngles.for_robot(robot)
    q0 = np.array([0.7853, -0.7853, -0.524])
    m0 = np.linalg.solve(T, q0)
    conv.set_posture(q0, [0, 0, 0])
    rng = np.random.default_rng(1)
    for _ in range(20):
        m = m0 + rng.uniform(-50, 50, 3)                 # motor rad
        c = np.rint((m - m0) * 4000 / (2 * math.pi))
        np.testing.assert_allclose(conv.angles(c), T @ m, atol=2e-5)
