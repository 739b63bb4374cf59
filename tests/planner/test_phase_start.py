"""Control vertices from a time-domain trajectory: crossings where the joint
turns, small loops pruned, a valid phase-space trajectory with nearly the
time-domain energy."""

import numpy as np
import pytest

from planner.phase_start import axis_times, phase_start, phase_start_vertices
from planner.phase_stages import crossings
from planner.problem import load_problem
from planner.splines import c2_cubic
from planner.trajectory import TimeDomainTrajectory

TAU = np.linspace(0.0, 1.0, 5)
# a three-link trajectory whose joint 3 overshoots -0.8 and comes back (one
# turn); near the C2 Powell optimum of the problem
TURNING = TimeDomainTrajectory(c2_cubic(TAU, [[0.0, 0.0, 0.0], [0.154, 0.317, 0.094],
                                              [0.376, 0.606, -0.223], [0.66, 0.738, -0.693],
                                              [0.8, 0.8, -0.8]]), 6.7)


def energy_ratio(problem, traj, **options):
    phase = phase_start(problem, traj, **options)
    assert phase.problems() == []
    return problem.evaluate(phase).result.energy_J / problem.evaluate(traj).result.energy_J, phase


def test_the_plain_cubic_becomes_a_phase_trajectory_with_the_same_energy():
    problem = load_problem("three-link")
    ratio, phase = energy_ratio(problem, problem.initial_time_domain())
    assert abs(ratio - 1.0) < 0.05
    assert [int(crossings(c.stages).sum()) for c in phase.curves] == [0, 0, 0]
    assert phase.duration == pytest.approx(10.0, rel=0.01)


def test_a_turning_joint_gets_a_crossing_and_the_energy_stays_within_5_percent():
    problem = load_problem("three-link")
    t = axis_times(TURNING, 2)
    assert t.size == 3                                   # start, one turn, end
    turn = float(TURNING.sample([t[1]]).q[0, 2])
    assert abs(float(TURNING.sample([t[1]]).qd[0, 2])) < 1e-9
    ratio, phase = energy_ratio(problem, TURNING)
    assert abs(ratio - 1.0) < 0.05
    stages = phase.curves[2].stages
    assert int(crossings(stages).sum()) == 1
    k = int(np.nonzero(crossings(stages))[0][0])
    assert stages[k, 0] == pytest.approx(turn, abs=0.02)  # the fit may move it a little
    assert problem.evaluate(phase).admissible


def test_single_link_start_keeps_the_energy():
    problem = load_problem("single-link-min-energy")
    ratio, _ = energy_ratio(problem, problem.initial_time_domain())
    assert abs(ratio - 1.0) < 0.05


def test_small_loops_are_pruned_and_a_still_joint_stays_still():
    # joint 1 steps back a little once; joint 2 never moves
    values = [[0.0, 0.5], [0.4, 0.5], [0.39999, 0.5], [0.8, 0.5], [1.0, 0.5]]
    traj = TimeDomainTrajectory(c2_cubic(TAU, values), 4.0)
    t = axis_times(traj, 0, prune=0.0)
    assert t.size == 4                                    # the loop is there
    q = traj.sample(t).q[:, 0]
    assert abs(q[2] - q[1]) < 0.05 * 1.0                  # ... and small
    assert axis_times(traj, 0, prune=0.05).size == 2
    v = phase_start_vertices(traj, vertices_per_arc=2, fit=False, prune=0.05)
    assert v[0].shape[0] == 4 and v[1].tolist() == [[0.5, 0.0], [0.5, 0.0]]
