"""Time-domain MDP: a quadratic bowl in the grid variables (exact optimum on
the lattice), the single-link problems against their optima in the C2 class
(linear programs), stage insertion, the combined MDP + Powell."""

import numpy as np
import pytest
from scipy.optimize import linprog

from planner.energy import EnergyResult
from planner.evaluation import Evaluator
from planner.mdp_time import MdpTime, insert_stages
from planner.methods import Chain
from planner.optimizer import Powell
from planner.problem import Evaluation, Tolerances, load_problem
from planner.splines import c2_cubic
from planner.trajectory import TimeDomainTrajectory

TAU = np.linspace(0.0, 1.0, 5)


class TimeBowl:
    """cost = |interior knot values - target|^2 + (omega - omega*)^2."""

    name = "time-bowl"
    n_joints = 2
    free_time = True
    q_start, q_end = np.zeros(2), np.array([1.0, -1.0])
    qd_start = qd_end = np.zeros(2)
    tolerances = Tolerances(max_evaluations=100000)

    def __init__(self, target, omega):
        self.target, self.omega = np.asarray(target, float), float(omega)

    def initial_time_domain(self, kind=None):
        values = np.outer(TAU, self.q_end) + 0.0      # the straight line (no -0.0)
        return TimeDomainTrajectory(c2_cubic(TAU, values), 4.0)

    def evaluate(self, traj):
        cost = float(np.sum((traj.spline.values[1:-1] - self.target) ** 2)
                     + (traj.omega - self.omega) ** 2)
        return Evaluation(cost, cost, EnergyResult(cost, True, traj.omega, "torque", 0.0, 1.0),
                          {}, True)


def lattice_target():
    start = (np.outer(TAU, [1.0, -1.0]) + 0.0)[1:-1]
    k = np.array([[2, 0], [-1, 1], [3, -2]])
    # the same arithmetic as the grid: base + k * step
    return start + k * 0.2, 4.0 + 3 * 0.4


def test_bowl_on_the_lattice_is_reached_exactly_with_shifts_then_a_tightening():
    target, omega = lattice_target()
    problem = TimeBowl(target, omega)
    r = MdpTime(stages=5, points=3, spacing=0.2, terminal_points=9).run(problem)
    assert r.best.cost == 0.0
    assert np.array_equal(r.trajectory.spline.values[1:-1], target)
    assert r.trajectory.omega == omega
    # three shifts walk the furthest coordinate (3 steps) to the target; the
    # next pass stays at the zeroth points: tighten; the halved grid finds
    # nothing better: stop
    assert [p["action"] for p in r.passes] == ["shift", "shift", "shift", "tighten", "stop"]
    assert [p["spacing_rad"] for p in r.passes] == [0.2] * 4 + [0.1]
    assert r.passes[3]["moved"] is False and r.stopped == "converged"


def test_first_pass_costs_planner_md_s_count():
    target, omega = lattice_target()
    r = MdpTime(stages=5, points=3, terminal_points=9, max_passes=2).run(TimeBowl(target, omega))
    Q, P, N, M = 3, 2, 5, 9
    formula = Q**P * ((N - 3) * (Q**P - 1) + M)
    assert r.passes[0]["trajectories"] == formula
    assert r.passes[0]["evaluations"] == formula - 1       # the current one is cached
    # after the shift the overlapping grid points come from the cache
    assert r.passes[1]["evaluations"] < formula - 1


def test_bowl_off_the_lattice_is_reached_within_the_final_spacing():
    target = np.array([[0.537, -0.111], [0.421, -0.9], [1.03, -0.2]])
    r = MdpTime(stages=5, rel_tol=1e-9, patience=3, min_spacing=0.01).run(
        TimeBowl(target, 5.33))
    final = r.grid[0]["final_spacing_rad"]
    assert np.max(np.abs(r.trajectory.spline.values[1:-1] - target)) <= 2 * final
    assert abs(r.trajectory.omega - 5.33) <= 0.4 * 2 * final / 0.2


def c2_class_optimum(n_stages, derivative):
    """min over the interior knot values of max |Y^(d)(tau)| for the clamped
    C2 cubic from 0 to 1.57 rad at rest (a linear program: Y^(d) is linear in
    the values). d = 2: the single-link minimum time is sqrt(s* / 30);
    d = 1: its minimum positive work at T = 1 s is s*^2 / 2 (velocity
    unimodal, kinetic energy at the peak)."""
    tau = np.linspace(0.0, 1.0, n_stages)
    ts = np.linspace(0.0, 1.0, 4001)
    n = n_stages - 2

    def curve(x):
        y = np.concatenate([[0.0], x, [1.57]])
        return c2_cubic(tau, y[:, None]).evaluate(ts)[derivative][:, 0]

    b = curve(np.zeros(n))
    A = np.stack([curve(np.eye(n)[i]) - b for i in range(n)], axis=1)
    rows, rhs = [np.hstack([A, -np.ones((ts.size, 1))])], [-b]
    if derivative == 2:
        rows.append(np.hstack([-A, -np.ones((ts.size, 1))]))
        rhs.append(b)
    res = linprog(np.r_[np.zeros(n), 1.0], A_ub=np.vstack(rows), b_ub=np.concatenate(rhs),
                  bounds=[(None, None)] * (n + 1))
    return res.x[-1]


def test_single_link_minimum_energy_reaches_the_c2_optimum():
    v_star = c2_class_optimum(5, derivative=1)
    optimum = 0.5 * v_star**2              # 1 kg at 1 m; t_p = 1 s is active
    r = MdpTime(stages=5, rel_tol=1e-3, patience=2).run(load_problem("single-link-min-energy"))
    assert r.best.admissible
    assert r.best.result.energy_J == pytest.approx(optimum, rel=2e-3)
    assert r.best.result.energy_J >= optimum * (1 - 1e-6)


def test_single_link_minimum_time_reaches_the_c2_optimum():
    optimum = np.sqrt(c2_class_optimum(3, derivative=2) / 30.0)
    r = MdpTime(stages=3, rel_tol=1e-4, patience=3).run(load_problem("single-link-min-time"))
    assert r.best.admissible
    assert r.trajectory.duration == pytest.approx(optimum, rel=1e-3)
    assert r.trajectory.duration >= optimum * (1 - 1e-9)


def test_inserting_stages_keeps_the_curve_and_its_energy():
    problem = load_problem("three-link")
    t3 = TimeDomainTrajectory(c2_cubic([0.0, 0.5, 1.0], [[0, 0, 0], [0.5, 0.3, -0.6],
                                                          [0.8, 0.8, -0.8]]), 7.0)
    t5 = insert_stages(t3, 5)
    assert t5.spline.tau.tolist() == TAU.tolist()
    ts = np.linspace(0.0, 1.0, 1001)
    for a, b in zip(t3.spline.evaluate(ts), t5.spline.evaluate(ts)):
        assert np.max(np.abs(a - b)) < 1e-12
    e3, e5 = problem.evaluate(t3), problem.evaluate(t5)
    assert e5.cost == pytest.approx(e3.cost, rel=1e-6)
    for bad in ((t3, 4), (t5, 3)):          # knots not among the new stages
        with pytest.raises(ValueError, match="cannot insert"):
            insert_stages(*bad)


def test_a_stage_sequence_starts_the_second_run_at_the_first_optimum():
    problem = load_problem("single-link-min-energy")
    r = MdpTime(stages=(3, 5), points=(5, 3)).run(problem)
    first = [p for p in r.passes if p["stages"] == 3]
    second = [p for p in r.passes if p["stages"] == 5]
    assert first and second and [g["stages"] for g in r.grid] == [3, 5]
    assert second[0]["cost_before"] == pytest.approx(first[-1]["cost"], rel=1e-9)
    assert r.grid[0]["points_per_stage"] == 5 and r.grid[1]["points_per_stage"] == 3


def test_mdp_followed_by_powell_improves_further():
    problem = load_problem("single-link-min-energy")
    ev = Evaluator(problem)
    chained = Chain("mdp+powell", [MdpTime(max_passes=4), Powell(refine=False)]).run(
        problem, evaluator=ev)
    alone = MdpTime(max_passes=4).run(problem)
    assert chained.best.cost <= alone.best.cost
    assert chained.evaluations == ev.evaluations > alone.evaluations
    assert {p["method"] for p in chained.passes} == {"mdp-time"}
