"""The random-start study of planner.md: C2 cubics with three interior points
per joint plus the time scale (ten variables for the three-link arm), each
drawn uniformly from :func:`planner.search_ranges.variable_ranges`, a start
that violates the torque limit (or any barrier) redrawn; from every start
run Powell, the time-domain MDP (3 points spaced 0.2 rad per intermediate
stage, 9 terminal points spaced 1 s) and the MDP followed by Powell; compare
the final energies.

Each start is one independent task (one worker runs all methods from it,
with a fresh evaluator per method, so that evaluation counts do not share a
cache; "mdp+powell" continues on the MDP's evaluator and counts both). The
draws are made in this process from one seeded generator, so the study does
not depend on the executor.

>>> from planner.problem import load_problem
>>> starts, draws = draw_starts(load_problem("three-link"), 2, seed=0)
>>> len(starts), draws >= 2, starts[0].spline.tau.tolist()
(2, True, [0.0, 0.25, 0.5, 0.75, 1.0])
"""

from __future__ import annotations

import statistics
import time
from functools import partial

import numpy as np

from planner.evaluation import Evaluator
from planner.mdp_time import MdpTime, insert_stages
from planner.optimizer import MethodError, Powell
from planner.parallel import problem_spec, worker_problem
from planner.search_ranges import variable_ranges
from planner.variables import TimeDomainVariables

__all__ = ["STUDY_METHODS", "draw_starts", "final_energies", "random_start_study", "run_start"]

STUDY_METHODS = ("powell", "mdp-time", "mdp+powell")
N_INTERIOR = 3


def draw_starts(problem, n: int, seed: int = 0, max_draws_per_start: int = 1000):
    """n admissible random starts and the number of draws it took."""
    base = insert_stages(problem.initial_time_domain("c2"), N_INTERIOR + 2)
    variables = TimeDomainVariables.for_trajectory(base, problem.free_time,
                                                   problem.qd_start, problem.qd_end)
    lo, hi = variable_ranges(problem, N_INTERIOR)
    rng = np.random.default_rng(seed)
    starts, draws = [], 0
    while len(starts) < n:
        if draws >= max_draws_per_start * max(n, 1):
            raise MethodError(f"random starts: only {len(starts)} of {draws} draws were "
                              "admissible; the ranges do not fit this problem")
        traj = variables.decode(rng.uniform(lo, hi))
        draws += 1
        if problem.evaluate(traj).admissible:
            starts.append(traj)
    return starts, draws


def _record(result, evaluations=None) -> dict:
    return {"energy_J": result.best.result.energy_J, "cost": result.best.cost,
            "admissible": result.best.admissible,
            "evaluations": result.evaluations if evaluations is None else evaluations,
            "duration_s": result.trajectory.duration, "wall_s": result.wall_s}


def run_start(spec, start, methods, max_evaluations=None) -> dict:
    """Every method from one start (a task; spec: a ProblemSpec or problem)."""
    problem = worker_problem(spec)
    out = {}
    if "powell" in methods:
        r = Powell(refine=False, max_evaluations=max_evaluations).run(
            problem, representation="c2", evaluator=Evaluator(problem), initial=start)
        out["powell"] = _record(r)
    if "mdp-time" in methods or "mdp+powell" in methods:
        ev = Evaluator(problem)
        t0 = time.perf_counter()
        r = MdpTime(stages=N_INTERIOR + 2, points=3, spacing=0.2, terminal_points=9,
                    terminal_spacing=1.0, max_evaluations=max_evaluations).run(
            problem, evaluator=ev, initial=start)
        if "mdp-time" in methods:
            out["mdp-time"] = _record(r)
        if "mdp+powell" in methods:
            r2 = Powell(refine=False, max_evaluations=max_evaluations).run(
                problem, representation="c2", evaluator=ev, initial=r.trajectory)
            rec = _record(r2, evaluations=ev.evaluations)
            rec["wall_s"] = time.perf_counter() - t0
            out["mdp+powell"] = rec
    return out


def random_start_study(problem, n: int = 100, methods=STUDY_METHODS, seed: int = 0,
                       executor=None, max_evaluations: int | None = None) -> dict:
    """Run the study; returns the JSON summary (per method: min, median and
    max final energy, mean evaluations) with every run."""
    methods = list(methods)
    unknown = [m for m in methods if m not in STUDY_METHODS]
    if unknown or not methods:
        raise MethodError(f"study methods must be among {', '.join(STUDY_METHODS)}, "
                          f"got {', '.join(unknown) or 'none'}")
    if n < 1:
        raise MethodError(f"--n must be at least 1, got {n}")
    t0 = time.perf_counter()
    starts, draws = draw_starts(problem, n, seed)
    if executor is None:
        task = partial(run_start, problem, methods=methods, max_evaluations=max_evaluations)
        runs = [task(s) for s in starts]
    else:
        task = partial(run_start, problem_spec(problem), methods=methods,
                       max_evaluations=max_evaluations)
        runs = list(executor.map(task, starts))
    summary = {"problem": problem.name, "starts": n, "draws": draws, "seed": seed,
               "methods": {}, "wall_s": None, "runs": runs}
    for m in methods:
        e = [r[m]["energy_J"] for r in runs if r[m]["admissible"]]
        ev = [r[m]["evaluations"] for r in runs]
        summary["methods"][m] = {
            "min_energy_J": min(e) if e else None,
            "median_energy_J": statistics.median(e) if e else None,
            "max_energy_J": max(e) if e else None,
            "mean_evaluations": statistics.fmean(ev),
            "admissible": len(e),
        }
    summary["wall_s"] = time.perf_counter() - t0
    return summary


def final_energies(summary: dict) -> dict:
    """Per method, the final energies of the admissible runs (for histograms)."""
    return {m: [r[m]["energy_J"] for r in summary["runs"] if r[m]["admissible"]]
            for m in summary["methods"]}
