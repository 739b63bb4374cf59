"""Phase-space MDP: quadratic bowls in the vertex coordinates (1-D moves
along the perpendicular and along the axis, the 2-D tessellation), the
pass cost of planner.md, the single-link bounds, the axis devices."""

from types import SimpleNamespace

import numpy as np
import pytest

from planner.energy import EnergyResult
from planner.mdp_phase import MdpPhase
from planner.phase_stages import build_curve, phase_trajectory, user_vertices
from planner.problem import Evaluation, Tolerances, load_problem


class PhaseBowl:
    """One joint; cost = squared distance of the user vertices from a target."""

    name = "phase-bowl"
    n_joints = 1
    free_time = True
    time_initial = 1.0
    axis_fraction = 0.5
    points_per_segment = 16
    energy = SimpleNamespace(period=0.01)
    tolerances = Tolerances(max_evaluations=100000)

    def __init__(self, vertices, target):
        self.phase_vertices = (np.asarray(vertices, float),)
        self.target = np.asarray(target, float)

    def evaluate(self, traj):
        cost = float(np.sum((user_vertices(traj)[0] - self.target) ** 2))
        return Evaluation(cost, cost, EnergyResult(cost, True, traj.duration, "torque", 0, 1),
                          {}, True)


STRAIGHT = [(0.0, 0.0), (0.25, 0.5), (0.5, 0.5), (0.75, 0.5), (1.0, 0.0)]
TURN = [(0.0, 0.0), (0.3, 0.5), (0.6, 0.0), (0.3, -0.5), (0.0, 0.0)]


def test_one_dimensional_move_along_the_perpendicular_reaches_the_bowl():
    target = np.array(STRAIGHT)
    target[2] += (0.0, 0.2)          # the chord of its neighbours is horizontal
    r = MdpPhase(points=3, spacing=0.1).run(PhaseBowl(STRAIGHT, target))
    assert r.best.cost < 1e-20
    assert np.allclose(user_vertices(r.trajectory)[0], target, atol=1e-12)


def test_a_crossing_moves_along_the_axis_to_the_bowl():
    target = np.array(TURN)
    target[2] = (0.8, 0.0)
    r = MdpPhase(points=3, spacing=0.1).run(PhaseBowl(TURN, target))
    V = user_vertices(r.trajectory)[0]
    assert r.best.cost < 1e-20 and V[2, 1] == 0.0
    assert V[2, 0] == pytest.approx(0.8, abs=1e-12)


def test_two_dimensional_tessellation_reaches_an_arbitrary_lattice_bowl():
    target = np.array(STRAIGHT) + [(0, 0), (0.0, 0.2), (0.1, -0.2), (0.0, -0.1), (0, 0)]
    r = MdpPhase(points=3, spacing=0.1, tessellation="2d").run(PhaseBowl(STRAIGHT, target))
    assert r.best.cost < 1e-20
    assert np.allclose(user_vertices(r.trajectory)[0], target, atol=1e-12)


def test_a_pass_costs_planner_md_s_count_per_joint():
    problem = load_problem("three-link")
    r = MdpPhase(points=3, max_passes=1).run(problem)
    Q, N = 3, 6                                   # six user vertices per joint
    per_joint = Q * (N - 3) * (Q - 1) + (Q - 1)
    assert [p["joint"] for p in r.passes] == [1, 2, 3]
    assert [p["trajectories"] for p in r.passes] == [per_joint] * 3
    assert all(p["evaluations"] <= per_joint for p in r.passes)
    assert r.passes[0]["evaluations"] == per_joint          # nothing cached before
    assert r.best.cost < r.initial.cost


def test_single_link_minimum_time_stays_above_the_bang_bang_optimum():
    optimum = 2.0 * np.sqrt(1.57 / 30.0)          # bang-bang at the 30 N m limit
    problem = load_problem("single-link-min-time")
    r = MdpPhase(points=5, rel_tol=1e-4, patience=3).run(problem)
    assert r.best.admissible and r.best.result.peak <= 30.0
    # within 15 % of the bang-bang optimum with three interior vertices (the
    # initial time-domain start takes 1 s)
    assert optimum <= r.trajectory.duration <= 1.15 * optimum


def test_the_curved_device_has_finite_acceleration_at_axis_points():
    V = [(0.0, 0.0), (0.1, 0.2), (0.3, 0.3), (0.5, 0.3), (0.7, 0.2), (0.8, 0.0)]
    problem = load_problem("three-link")
    peaks = {}
    for device in ("curved", "flat"):
        for period in (0.01, 0.0025):
            traj = phase_trajectory(problem, [np.array(V)] * 3, sample_period=period,
                                    device=device)
            peaks[device, period] = problem.evaluate(traj).result.peak
    # flat: singular at the axis, the sampled peak grows like period^-1/2
    assert peaks["flat", 0.0025] > 1.8 * peaks["flat", 0.01]
    assert peaks["curved", 0.0025] == pytest.approx(peaks["curved", 0.01], rel=0.05)
    c = build_curve(V, "curved")
    assert c.axis_limit(0, 0) == pytest.approx(c.axis_limit(c.n_segments - 1, 1), rel=1e-9)
    assert np.isfinite(c.axis_limit(0, 0)) and np.isinf(build_curve(V, "flat").axis_limit(0, 0))
    # the curve meets the axis exactly at the user's end vertices
    assert c.timeline[1][[0, -1]] == pytest.approx([0.0, 0.8], abs=1e-12)


def _faster(vertices, factor):
    v = np.array(vertices, float)
    v[:, 1] *= factor
    return v


def test_own_timing_rests_a_joint_that_arrives_first():
    problem = load_problem("three-link")
    V = [np.array(v) for v in problem.phase_vertices]
    V[2] = _faster(V[2], 2.0)                      # joint 3 twice as fast: half the time
    own = phase_trajectory(problem, V, timing="own")
    stretch = phase_trajectory(problem, V)
    T = own.own_durations
    assert T[2] == pytest.approx(0.5 * T[0], rel=1e-9)
    assert own.duration == stretch.duration == pytest.approx(T[0])
    s = own.sample(np.linspace(0.0, own.duration, 201))
    late = s.t > T[2] + 1e-9
    # joint 3 rests at its end state from its own arrival on; joints 1, 2 as stretched
    assert np.allclose(s.q[late, 2], -0.8, atol=1e-12) and np.all(s.qd[late, 2] == 0.0)
    z = stretch.sample(s.t)
    assert np.array_equal(s.q[:, :2], z.q[:, :2]) and np.array_equal(s.qd[:, :2], z.qd[:, :2])
    assert np.all(np.abs(z.qd[late[:-1].nonzero()[0], 2]) > 0.0)   # stretched: still moving
    # each joint's motion is its own curve run in its own time: 0.8 rad in T_j
    i = np.searchsorted(s.t, T[2])
    assert np.trapezoid(s.qd[:i + 1, 2], s.t[:i + 1]) == pytest.approx(-0.8, abs=2e-3)
    assert own.key() != stretch.key()
    # a prescribed time scales every joint to it whatever the timing
    fixed_own = type(own)(own.curves, 9.0, own.sample_period, "own")
    fixed = type(own)(own.curves, 9.0, own.sample_period, "stretch")
    assert np.array_equal(fixed_own.sample([1.0, 4.5]).q, fixed.sample([1.0, 4.5]).q)
    with pytest.raises(ValueError, match="phase timing"):
        MdpPhase(timing="slowest")


def test_own_timing_reaches_the_published_phase_space_energy_on_the_same_sense_arm():
    # planner.md's published run: 237 -> 135 J in 702 evaluations
    problem = load_problem("three-link-same-sense")
    r = MdpPhase(timing="own", max_evaluations=702).run(problem)
    assert r.evaluations <= 702
    assert r.best.admissible and r.best.result.peak <= 5.0
    assert r.best.cost <= 135.0
    assert r.initial.cost == pytest.approx(208.28, abs=0.01)
    assert r.grid[0]["timing"] == "own" and r.stopped == "converged"
    # the joints really run on their own times: joint 3 arrives well before the others
    T = r.trajectory.own_durations
    assert T[2] < 0.5 * T.max()
    assert r.trajectory.duration == pytest.approx(T.max())


def test_three_link_nears_135_j_only_with_a_five_times_coarser_grid():
    # the default arm: own timing with planner.md's delta = 0.1 stops near 150 J
    # (docs/planner.md, "Phase-space fidelity"); joints 3, 2, 1 in that order,
    # no clipping margin and delta = 0.5 reached the published 135 J on the model
    # without the supply voltage, and 139 J within it (joint speeds up to the
    # 0.6 rad/s the 24 V supply drives: planner.constraints)
    problem = load_problem("three-link")
    r = MdpPhase(timing="own", joint_order=(3, 2, 1), margin=0.0, spacing=0.5,
                 max_evaluations=702).run(problem)
    assert r.evaluations <= 702 and r.best.admissible
    assert r.best.cost <= 140.0 < r.initial.cost
    assert [p["joint"] for p in r.passes[:3]] == [3, 2, 1]
    with pytest.raises(ValueError, match="joint order"):
        MdpPhase(joint_order=(1, 1, 2)).run(problem)
