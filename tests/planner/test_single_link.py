"""The single-link arm's A1 and B2 models against analytic profiles."""

import numpy as np
import pytest

from planner.single_link import SingleLinkModel
from planner.splines import c1_cubic, c2_cubic
from planner.trajectory import TimeDomainTrajectory

THETA = 1.57


def test_b2_energy_of_a_cubic_is_the_peak_kinetic_energy():
    # tau * thetadot > 0 exactly while accelerating: the work is 1/2 I v_max^2
    T = 0.8
    traj = TimeDomainTrajectory(c2_cubic([0, 1], [[0.0], [THETA]]), T)
    r = SingleLinkModel("single-link", "B2", samples=4001).evaluate(traj)
    assert r.energy_J == pytest.approx(0.5 * (1.5 * THETA / T) ** 2, rel=1e-6)
    assert r.peak == pytest.approx(6 * THETA / T**2, rel=1e-9)   # I = 1 kg m^2
    assert r.admissible


def test_b2_energy_of_the_bang_bang_profile():
    # constant acceleration a to the middle, then -a: a C1 cubic with one
    # interior knot represents it exactly; work = 1/2 v_mid^2
    a = 29.9      # just inside the 30 N m limit
    T = 2 * np.sqrt(THETA / a)
    v_mid = a * T / 2
    traj = TimeDomainTrajectory(
        c1_cubic([0, 0.5, 1], [[0.0], [THETA / 2], [THETA]], [[0.0], [v_mid * T], [0.0]]), T)
    r = SingleLinkModel("single-link", "B2", samples=4001).evaluate(traj)
    assert r.energy_J == pytest.approx(0.5 * v_mid**2, rel=1e-6)
    assert r.peak == pytest.approx(a, rel=1e-9)
    assert r.admissible


def test_a1_has_no_energy_and_limits_torque():
    traj = TimeDomainTrajectory(c2_cubic([0, 1], [[0.0], [THETA]]), 0.4)
    r = SingleLinkModel("single-link", "A1").evaluate(traj)
    assert r.energy_J is None
    assert not r.admissible and r.peak > 30.0
