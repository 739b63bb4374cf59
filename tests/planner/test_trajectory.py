"""Sampled trajectories, the period grid and integration samples."""

import numpy as np
import pytest

from planner.splines import c1_cubic
from planner.trajectory import SampledTrajectory, TimeDomainTrajectory, period_grid


def test_period_grid_reaches_the_end():
    assert period_grid(20.0, 0.01).size == 2001
    g = period_grid(0.4576, 0.01)
    assert g[-1] == pytest.approx(0.46) and g[-2] < 0.4576


def test_resampling_is_linear_interpolation_and_holds_the_end():
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([[0.0], [2.0], [3.0]])
    s = SampledTrajectory(t, q, np.zeros_like(q)).resample(0.5)
    assert s.t.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert s.q[:, 0].tolist() == [0.0, 1.0, 2.0, 2.5, 3.0]
    assert SampledTrajectory(t, q, q).sample([5.0]).q[0, 0] == 3.0


def test_integration_samples_take_both_sides_of_a_knot():
    # a C1 cubic whose acceleration jumps at the knot tau = 0.5
    sp = c1_cubic([0, 0.5, 1], [[0.0], [0.5], [1.0]], [[0.0], [2.0], [0.0]])
    traj = TimeDomainTrajectory(sp, 2.0)
    s = traj.integration_samples(5)
    k = np.nonzero(s.t == 1.0)[0]
    assert k.size == 2
    left, right = s.qdd[k[0], 0], s.qdd[k[1], 0]
    assert left == pytest.approx(traj.sample([1.0 - 1e-9]).qdd[0, 0], abs=1e-6)
    assert right == pytest.approx(traj.sample([1.0 + 1e-9]).qdd[0, 0], abs=1e-6)
    assert abs(left - right) > 0.1
    assert np.all(np.diff(s.t) >= 0)
