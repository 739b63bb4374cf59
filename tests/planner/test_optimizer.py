"""Powell with knot refinement: convergence on the single-link minimum-time
problem, lower energies on the reference problems, exact counting."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from planner.evaluation import Evaluator
from planner.optimizer import KnotRefinementOptimizer, Powell
from planner.problem import load_problem


def test_single_link_minimum_time_reaches_the_bang_bang_optimum():
    problem = load_problem("single-link-min-time")
    result = Powell().run(problem, representation="c1")
    optimum = 2 * np.sqrt(1.57 / 30.0)
    assert result.best.admissible
    assert result.trajectory.duration == pytest.approx(optimum, rel=0.01)
    assert result.best.result.peak <= 30.0


@pytest.mark.parametrize("kind", ["c1", "c2", "quartic"])
def test_powell_lowers_the_three_link_energy(kind):
    problem = load_problem("three-link")
    result = Powell(max_evaluations=300).run(problem, representation=kind)
    assert result.best.admissible
    assert result.best.result.energy_J < 0.9 * result.initial.result.energy_J
    assert result.representation == kind and result.evaluations <= 300


def test_powell_lowers_the_v15_energy():
    problem = load_problem("v15-pick-place")
    try:
        result = Powell(max_evaluations=40).run(problem)
    finally:
        problem.close()
    assert result.best.admissible
    assert result.best.result.energy_J < 0.8 * result.initial.result.energy_J


def test_every_evaluation_is_counted_exactly(monkeypatch):
    from planner.problem import Problem

    problem = load_problem("three-link")
    calls = []
    original = Problem.evaluate
    monkeypatch.setattr(Problem, "evaluate",
                        lambda self, tr: calls.append(1) or original(self, tr))
    result = Powell(max_evaluations=137).run(problem, representation="c2")
    assert result.evaluations == len(calls) <= 137
    assert result.stopped == "evaluation budget"
    # scipy's line searches asked for more than the model ran: cache hits
    assert result.calls == result.evaluations + result.cache_hits


def test_refinement_never_loses_cost():
    result = Powell().run(load_problem("single-link-min-energy"))
    costs = [lv.cost for lv in result.levels]
    assert all(b <= a + 1e-12 for a, b in zip(costs, costs[1:]))
    assert [lv.n_interior for lv in result.levels][:2] == [1, 3]


class StandStill(KnotRefinementOptimizer):
    """A method that never moves: shows the interface and the loop's stop rule."""

    name = "stand-still"

    def minimise_level(self, cost, x0, f0, budget, epsilon):
        return x0, f0, 1


def test_a_method_plugs_into_the_refinement_loop():
    problem = load_problem("three-link")
    evaluator = Evaluator(problem)
    result = StandStill().run(problem, representation="c1", evaluator=evaluator)
    assert [lv.n_interior for lv in result.levels] == [1, 3]
    assert result.stopped == "refinement gained less than delta"
    assert result.best.cost == pytest.approx(result.initial.cost, rel=1e-9)
    assert evaluator.evaluations == result.evaluations == 3   # initial, 1 knot, 3 knots


def test_parallel_map_counts_and_caches_like_serial():
    problem = load_problem("three-link")
    base = problem.initial_time_domain()
    from planner.trajectory import TimeDomainTrajectory

    trajs = [TimeDomainTrajectory(base.spline, w) for w in (6.0, 8.0, 6.0, 10.0)]
    serial = Evaluator(problem)
    with ThreadPoolExecutor(2) as pool:
        parallel = Evaluator(problem, executor=pool)
        a = parallel.map(trajs)
    b = [serial.evaluate(t) for t in trajs]
    assert [x.cost for x in a] == [x.cost for x in b]
    assert parallel.evaluations == serial.evaluations == 3
    assert parallel.cache_hits == serial.cache_hits == 1
