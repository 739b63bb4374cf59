"""Baselines to compare the MDP with (planner.md, "Optimisers"): full
dynamic programming on a coarse (angle, velocity) grid, simulated annealing
with the reference schedule, differential evolution (the "genetic"
method) and scipy's dual annealing. All evaluate through the same
:class:`~planner.evaluation.Evaluator`, so evaluations count the same way.

The global methods search the C2 variables of planner.md's random-start
study (three interior points per joint and the time scale) within
:func:`planner.search_ranges.variable_ranges`.

>>> from planner.problem import load_problem
>>> r = Annealing(max_evaluations=200, seed=1).run(load_problem("single-link-min-energy"))
>>> r.evaluations <= 200, r.best.cost <= r.initial.cost
(True, True)
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import differential_evolution, dual_annealing

from planner.evaluation import Evaluator
from planner.mdp import pass_trajectories
from planner.mdp_time import MdpTime, insert_stages
from planner.optimizer import MethodError, Optimizer, Result
from planner.search_ranges import variable_ranges
from planner.splines import quartic
from planner.trajectory import TimeDomainTrajectory
from planner.variables import TimeDomainVariables

__all__ = ["Annealing", "DifferentialEvolution", "DualAnnealing", "FullDp"]


class _Budget(Exception):
    pass


class FullDp(MdpTime):
    """Full dynamic programming: every intermediate stage has (Q R)^P points
    (Q angles and R velocities per joint); segments are quartics (values and
    knot velocities free, C2). Same backward pass and links as the MDP; one
    pass by default ("global on the grid"). Refuses a grid whose pass needs
    more evaluations than the budget (planner.md: over 2e12 for a coarse
    three-joint grid).

    :param velocity_points: R per joint (odd).
    :param velocity_spacing: rad/s.
    """

    name = "dp"
    kind = "quartic"

    def __init__(self, stages=None, points=3, spacing=0.2, velocity_points: int = 3,
                 velocity_spacing: float = 0.2, max_passes: int = 1, **kwargs) -> None:
        super().__init__(stages=stages, points=points, spacing=spacing,
                         max_passes=max_passes, **kwargs)
        self.velocity_points = int(velocity_points)
        self.velocity_spacing = float(velocity_spacing)

    def coordinates(self, traj):
        sp = traj.spline
        return np.hstack([sp.values[1:-1], sp.slopes[1:-1] / traj.omega])

    def coordinate_grid(self, n_joints, points, spacing):
        return ([points] * n_joints + [self.velocity_points] * n_joints,
                [spacing] * n_joints + [self.velocity_spacing] * n_joints)

    def grid_extra(self, counts, steps):
        return {"velocity_points_per_joint": self.velocity_points,
                "velocity_spacing_rad_s": self.velocity_spacing}

    def build(self, problem, tau, coords, omega):
        P = problem.n_joints
        values = np.vstack([problem.q_start, coords[:, :P], problem.q_end])
        slopes = np.vstack([omega * problem.qd_start, omega * coords[:, P:],
                            omega * problem.qd_end])
        return TimeDomainTrajectory(quartic(tau, values, slopes), float(omega))

    def prepare(self, problem, traj, n_stages):
        c2 = insert_stages(traj, n_stages)
        sp = c2.spline      # the quartic on the C2 cubic's values and slopes is the same curve
        S = (self.points if isinstance(self.points, int) else max(self.points)) ** problem.n_joints
        S *= self.velocity_points ** problem.n_joints
        M = self.terminal_points if problem.free_time else 1
        need = pass_trajectories([1] + [S] * (n_stages - 2) + [M])
        budget = (problem.tolerances.max_evaluations if self.max_evaluations is None
                  else self.max_evaluations)
        if need > budget:
            raise MethodError(f"dp: one pass on this grid needs {need} evaluations "
                              f"({S} points per stage, {n_stages} stages), more than the budget "
                              f"of {budget}; use fewer points or stages, or --max-evaluations")
        return TimeDomainTrajectory(quartic(sp.tau, sp.values, sp.slopes), c2.omega)


class _Global(Optimizer):
    """Shared set-up of the global baselines: C2 variables, ranges, budget."""

    def __init__(self, n_interior: int = 3, seed: int = 0,
                 max_evaluations: int | None = None) -> None:
        self.n_interior = int(n_interior)
        self.seed = int(seed)
        self.max_evaluations = max_evaluations

    def setup(self, problem, evaluator, initial):
        ev = evaluator or Evaluator(problem)
        traj = initial if initial is not None else problem.initial_time_domain("c2")
        initial_eval = ev.evaluate(traj)
        traj = insert_stages(traj, self.n_interior + 2)
        variables = TimeDomainVariables.for_trajectory(traj, problem.free_time,
                                                       problem.qd_start, problem.qd_end)
        lo, hi = variable_ranges(problem, self.n_interior)
        max_eval = (problem.tolerances.max_evaluations if self.max_evaluations is None
                    else int(self.max_evaluations))
        start = ev.evaluations

        def cost(x):
            if ev.evaluations - start >= max_eval:
                raise _Budget
            return ev.cost(variables.decode(x))

        x0 = np.clip(variables.encode(traj), lo, hi)
        return ev, initial_eval, variables, lo, hi, cost, x0, start, max_eval

    def finish(self, problem, ev, initial_eval, start, t0, stopped, passes=()):
        """The result: the best trajectory the evaluator has seen."""
        best_eval, best_traj = ev.best
        return Result(self.name, "c2", problem.name, initial_eval, best_eval, best_traj,
                      ev.evaluations - start, ev.calls, ev.cache_hits,
                      time.perf_counter() - t0, [], stopped, list(passes), [])


class Annealing(_Global):
    """Simulated annealing with planner.md's schedule: T0 = 500 J, cooling by
    0.9 after 5000 accepted or 10000 attempted moves. A move redraws one
    variable, chosen at random, uniformly from its range (choice: planner.md
    says "moves drawn uniformly from the ranges"); Metropolis acceptance.
    Stops at ``T_min`` or the evaluation budget."""

    name = "annealing"

    def __init__(self, T0: float = 500.0, cooling: float = 0.9, accepted_per_level: int = 5000,
                 attempted_per_level: int = 10000, T_min: float = 1e-3, **kwargs) -> None:
        super().__init__(**kwargs)
        self.T0, self.cooling, self.T_min = float(T0), float(cooling), float(T_min)
        self.accepted_per_level = int(accepted_per_level)
        self.attempted_per_level = int(attempted_per_level)

    def run(self, problem, *, representation=None, evaluator=None, initial=None) -> Result:
        t0 = time.perf_counter()
        ev, initial_eval, variables, lo, hi, cost, x, start, _ = self.setup(
            problem, evaluator, initial)
        rng = np.random.default_rng(self.seed)
        passes = []
        T = self.T0
        stopped = "temperature limit"
        try:
            f = cost(x)
            best_f = f
            while T >= self.T_min:
                accepted = attempted = 0
                while accepted < self.accepted_per_level and attempted < self.attempted_per_level:
                    i = int(rng.integers(x.size))
                    y = x.copy()
                    y[i] = rng.uniform(lo[i], hi[i])
                    fy = cost(y)
                    attempted += 1
                    if fy <= f or rng.random() < math.exp(-(fy - f) / T):
                        x, f = y, fy
                        accepted += 1
                        best_f = min(best_f, f)
                passes.append({"pass": len(passes) + 1, "kind": "annealing", "temperature": T,
                               "cost": best_f, "accepted": accepted, "attempted": attempted,
                               "evaluations": ev.evaluations - start})
                T *= self.cooling
        except _Budget:
            stopped = "evaluation budget"
        return self.finish(problem, ev, initial_eval, start, t0, stopped, passes)


class DifferentialEvolution(_Global):
    """scipy's differential evolution (a genetic method: mutation, crossover,
    selection over a population), seeded, no final gradient polish; each
    generation's population is evaluated together through the evaluator
    (in parallel when it has an executor)."""

    name = "genetic"

    def __init__(self, popsize: int = 15, mutation=(0.5, 1.0), recombination: float = 0.7,
                 **kwargs) -> None:
        super().__init__(**kwargs)
        self.popsize = int(popsize)
        self.mutation = mutation
        self.recombination = float(recombination)

    def run(self, problem, *, representation=None, evaluator=None, initial=None) -> Result:
        t0 = time.perf_counter()
        ev, initial_eval, variables, lo, hi, cost, x0, start, max_eval = self.setup(
            problem, evaluator, initial)
        passes = []

        def population(func, xs):
            xs = list(xs)
            trajs = [variables.decode(x) for x in xs]
            if ev.evaluations - start + ev.pending(trajs) > max_eval:
                raise _Budget
            return [e.cost for e in ev.map(trajs)]

        def generation(intermediate_result):
            passes.append({"pass": len(passes) + 1, "kind": "generation",
                           "cost": float(intermediate_result.fun),
                           "evaluations": ev.evaluations - start})

        D = x0.size
        maxiter = max(1, max_eval // (self.popsize * D) - 1)
        stopped = "converged"
        try:
            differential_evolution(cost, list(zip(lo, hi)), maxiter=maxiter,
                                   popsize=self.popsize, mutation=self.mutation,
                                   recombination=self.recombination, rng=self.seed,
                                   polish=False, updating="deferred", workers=population,
                                   x0=x0, callback=generation)
        except _Budget:
            stopped = "evaluation budget"
        return self.finish(problem, ev, initial_eval, start, t0, stopped, passes)


class DualAnnealing(_Global):
    """scipy's dual annealing (generalised simulated annealing with local
    searches), seeded, started at the initial trajectory, within the budget."""

    name = "dual-annealing"

    def run(self, problem, *, representation=None, evaluator=None, initial=None) -> Result:
        t0 = time.perf_counter()
        ev, initial_eval, variables, lo, hi, cost, x0, start, max_eval = self.setup(
            problem, evaluator, initial)
        stopped = "converged"
        try:
            dual_annealing(cost, list(zip(lo, hi)), maxfun=max_eval, rng=self.seed, x0=x0)
        except _Budget:
            stopped = "evaluation budget"
        return self.finish(problem, ev, initial_eval, start, t0, stopped)
