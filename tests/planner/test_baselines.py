"""Baselines: full dynamic programming, simulated annealing (planner.md's
schedule), differential evolution, dual annealing; all counted by the one
evaluator, seeded, within their budgets."""

import numpy as np
import pytest

from planner.baselines import Annealing, DifferentialEvolution, DualAnnealing, FullDp
from planner.evaluation import Evaluator
from planner.optimizer import MethodError
from planner.problem import load_problem
from planner.search_ranges import THREE_LINK_RANGES, variable_ranges


def test_full_dp_pass_costs_its_grid_and_never_loses():
    problem = load_problem("single-link-min-energy")
    ev = Evaluator(problem)
    r = FullDp(stages=4, points=3, velocity_points=3, terminal_points=3).run(problem, evaluator=ev)
    S, N, M = 9, 4, 3                      # (Q R)^P points per stage
    assert r.passes[0]["trajectories"] == S * ((N - 3) * (S - 1) + M)
    assert r.evaluations == ev.evaluations <= 1 + S * ((N - 3) * (S - 1) + M)
    assert r.representation == "quartic" and r.best.cost <= r.initial.cost


def test_full_dp_refuses_a_grid_beyond_the_budget():
    with pytest.raises(MethodError, match="needs 488390625 evaluations"):
        FullDp(stages=5, points=5, velocity_points=5, max_evaluations=10**6).run(
            load_problem("three-link"))


def test_annealing_follows_the_reference_schedule():
    problem = load_problem("single-link-min-energy")
    method = Annealing(accepted_per_level=20, attempted_per_level=40, max_evaluations=400,
                       seed=3)
    r = method.run(problem)
    temps = [p["temperature"] for p in r.passes]
    assert temps[:3] == pytest.approx([500.0, 450.0, 405.0])       # T0, cooling 0.9
    assert all(p["accepted"] == 20 or p["attempted"] == 40 for p in r.passes)
    assert r.evaluations <= 400 and r.stopped == "evaluation budget"
    again = method.run(problem)
    assert again.best.cost == r.best.cost                          # seeded


def test_genetic_and_dual_annealing_improve_within_their_budgets():
    problem = load_problem("single-link-min-energy")
    costs = {}
    for method in (DifferentialEvolution(max_evaluations=1500, seed=1),
                   DualAnnealing(max_evaluations=1000, seed=1)):
        r = method.run(problem)
        assert r.evaluations <= method.max_evaluations
        assert r.best.admissible and r.best.cost < 0.9 * r.initial.cost
        costs[method.name] = r.best.cost
    again = DifferentialEvolution(max_evaluations=1500, seed=1).run(problem)
    assert again.best.cost == costs["genetic"]                      # seeded


def test_three_link_ranges_are_planner_md_s_table():
    lo, hi = variable_ranges(load_problem("three-link"), 3)
    pts = THREE_LINK_RANGES["points"]
    assert lo.reshape(-1)[:9].tolist() == [pts[k][j][0] for j in range(3) for k in range(3)]
    assert hi[4] == 0.9 and (lo[5], hi[5]) == (0.2, 1.2)     # joint 2, point 3: 0.2 .. 1.2
    assert (lo[-1], hi[-1]) == (2.0, 20.0)
    assert np.all(lo < hi)
