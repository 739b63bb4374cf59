"""Optimisers: the interface every method implements, the knot-refinement
outer loop they share, and Powell's direction-set method (scipy's).

Interface: ``Optimizer.run(problem, ...) -> Result``. Every evaluation goes
through one :class:`~planner.evaluation.Evaluator` (exact counter, cache of
identical trajectories, optional Executor), passed in or made by ``run``.

Time-domain methods subclass :class:`KnotRefinementOptimizer` and implement
only :meth:`~KnotRefinementOptimizer.minimise_level` (one knot vector); the
base class owns the refinement loop of planner.md: start with one interior
knot, converge, halve every interval without changing the curve, restart,
stop when a refinement gains less than delta (or the knot count or the
evaluation budget is reached).

>>> from planner.problem import load_problem
>>> result = Powell(max_evaluations=60).run(load_problem("single-link-min-energy"))
>>> result.evaluations <= 60 + 1, result.best.cost < result.initial.cost
(True, True)
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from planner.evaluation import Evaluator
from planner.splines import KINDS
from planner.variables import TimeDomainVariables
from v15base.errors import UserError

__all__ = ["KnotRefinementOptimizer", "Level", "METHODS", "MethodError", "Optimizer", "Powell",
           "Result"]


class MethodError(UserError, ValueError):
    """A method cannot run as configured (grid too large, bad option); the
    message names the option."""


@dataclass(frozen=True)
class Level:
    """One knot vector of the refinement loop."""

    n_interior: int
    variables: int
    cost: float
    evaluations: int      # cumulative at the end of the level
    iterations: int


@dataclass
class Result:
    """What an optimiser run produced."""

    method: str
    representation: str
    problem: str
    initial: object                  # Evaluation of the start
    best: object                     # Evaluation of the result
    trajectory: object               # the resulting trajectory
    evaluations: int
    calls: int
    cache_hits: int
    wall_s: float
    levels: list[Level] = field(default_factory=list)
    stopped: str = ""
    passes: list[dict] = field(default_factory=list)   # MDP passes (docs/planner.md)
    grid: list[dict] = field(default_factory=list)     # the MDP grids the passes ran on
    initial_trajectory: object = None                  # where the run started (for plots)

    def summary(self) -> dict:
        """The ``v15 plan --json`` fields (``setpoints`` is added by the CLI)."""
        r = self.best.result
        return {
            "method": self.method,
            "representation": self.representation,
            "problem": self.problem,
            "initial_energy_J": self.initial.result.energy_J,
            "initial_cost": self.initial.cost,
            "energy_J": r.energy_J,
            "cost": self.best.cost,
            "duration_s": r.duration_s,
            "evaluations": self.evaluations,
            "cache_hits": self.cache_hits,
            "wall_s": self.wall_s,
            "admissible": self.best.admissible,
            r.peak_key: r.peak,
            "levels": [{"n_interior": lv.n_interior, "variables": lv.variables,
                        "cost": lv.cost, "evaluations": lv.evaluations,
                        "iterations": lv.iterations} for lv in self.levels],
            "stopped": self.stopped,
            "passes": list(self.passes),
            "grid": list(self.grid),
        }


class Optimizer(ABC):
    """A planning method."""

    name: str = ""

    @abstractmethod
    def run(self, problem, *, representation: str | None = None,
            evaluator: Evaluator | None = None, initial=None) -> Result:
        """Optimise the problem from ``initial`` (default: the problem's own
        initial trajectory in ``representation``)."""


class _Budget(Exception):
    pass


class KnotRefinementOptimizer(Optimizer):
    """Time-domain optimiser with the knot-refinement outer loop.

    Tolerances default to the problem's ([tolerances] of its file):
    ``epsilon`` ends one knot vector's optimisation (a full iteration gains
    less), ``delta`` ends the refinement (a refinement gains less),
    ``max_interior`` caps the interior knots per joint, ``max_evaluations``
    caps the energy-model runs.
    """

    def __init__(self, epsilon: float | None = None, delta: float | None = None,
                 max_interior: int | None = None, max_evaluations: int | None = None,
                 refine: bool = True) -> None:
        self.epsilon = epsilon
        self.delta = delta
        self.max_interior = max_interior
        self.max_evaluations = max_evaluations
        self.refine = refine

    @abstractmethod
    def minimise_level(self, cost, x0: np.ndarray, f0: float, budget: int,
                       epsilon: float) -> tuple[np.ndarray, float, int]:
        """Minimise cost(x) from x0 (cost f0) with at most ``budget`` more
        evaluations; returns (x, f, iterations). May raise _Budget."""

    def run(self, problem, *, representation=None, evaluator=None, initial=None) -> Result:
        kind = representation or problem.representation
        if kind not in KINDS:
            raise ValueError(f"{self.name}: representation {kind!r} is not one of {KINDS}")
        tol = problem.tolerances
        epsilon = tol.epsilon if self.epsilon is None else self.epsilon
        delta = tol.delta if self.delta is None else self.delta
        max_interior = tol.max_interior if self.max_interior is None else self.max_interior
        max_eval = tol.max_evaluations if self.max_evaluations is None else self.max_evaluations
        ev = evaluator or Evaluator(problem)
        start_count = ev.evaluations
        t0 = time.perf_counter()

        traj = initial if initial is not None else problem.initial_time_domain(kind)
        variables = TimeDomainVariables.for_trajectory(traj, problem.free_time,
                                                       problem.qd_start, problem.qd_end)
        initial_eval = ev.evaluate(traj)
        x = variables.encode(traj)
        if variables.n_interior == 0:
            variables, x = variables.refined_trajectory(x)   # one interior knot, same curve

        def cost(xv):
            if ev.evaluations - start_count >= max_eval:
                raise _Budget
            return ev.cost(variables.decode(xv))

        f = cost(x)
        levels: list[Level] = []
        previous = None
        stopped = "converged"
        while True:
            budget = max_eval - (ev.evaluations - start_count)
            try:
                x, f, iterations = self.minimise_level(cost, x, f, budget, epsilon)
            except _Budget:
                iterations = -1
            # the best point seen on this knot vector (a budget stop keeps it)
            best_eval, best_traj = ev.best
            sp = getattr(best_traj, "spline", None)
            if (best_eval.cost < f and sp is not None and sp.kind == variables.kind
                    and np.array_equal(sp.tau, variables.tau)):
                x, f = variables.encode(best_traj), best_eval.cost
            levels.append(Level(variables.n_interior, variables.size, float(f),
                                ev.evaluations - start_count, iterations))
            if iterations < 0 or ev.evaluations - start_count >= max_eval:
                stopped = "evaluation budget"
                break
            if previous is not None and previous - f < delta:
                stopped = "refinement gained less than delta"
                break
            if not self.refine:
                break
            if 2 * variables.n_interior + 1 > max_interior:
                stopped = "knot limit"
                break
            previous = f
            variables, x = variables.refined_trajectory(x)

        trajectory = variables.decode(x)
        best = ev.evaluate(trajectory)
        return Result(self.name, kind, problem.name, initial_eval, best, trajectory,
                      ev.evaluations - start_count, ev.calls, ev.cache_hits,
                      time.perf_counter() - t0, levels, stopped)


class Powell(KnotRefinementOptimizer):
    """scipy's Powell (Brent line minimisations; the direction of largest
    decrease is discarded), stopped when a full iteration gains less than
    epsilon (an absolute tolerance on the cost). ``xtol`` is scipy's line
    search tolerance (relative, default from the problem)."""

    name = "powell"

    def __init__(self, *args, xtol: float | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.xtol = xtol
        self._problem_xtol = 1.0e-4

    def run(self, problem, **kwargs) -> Result:
        self._problem_xtol = problem.tolerances.xtol
        return super().run(problem, **kwargs)

    def minimise_level(self, cost, x0, f0, budget, epsilon):
        if budget <= 0:
            raise _Budget
        state = {"f": f0, "iterations": 0}

        def stop_on_small_gain(intermediate_result):
            state["iterations"] += 1
            gain = state["f"] - intermediate_result.fun
            state["f"] = intermediate_result.fun
            if gain < epsilon:
                raise StopIteration

        # the evaluation budget is enforced by cost() (it raises _Budget at
        # the exact count); scipy's own maxfev counts cache hits too, so it is
        # only a backstop here
        res = minimize(cost, x0, method="Powell", callback=stop_on_small_gain,
                       options={"xtol": self.xtol or self._problem_xtol, "ftol": 0.0,
                                "maxfev": 100 * int(budget) + 1000})
        return np.asarray(res.x, float), float(res.fun), state["iterations"]


METHODS = {"powell": Powell}
