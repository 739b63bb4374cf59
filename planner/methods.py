"""The planning methods by name (``v15 plan --method``), and the combined
methods that run one after the other on one evaluator (one cache, one
count).

- ``powell``: Powell with knot refinement (issue 6);
- ``mdp-time``, ``mdp-phase``: the two MDPs;
- ``mdp-time+phase``: time-domain MDP, then phase-space MDP started from its
  result (control vertices derived automatically, :mod:`planner.phase_start`);
- ``mdp+powell``: time-domain MDP, then Powell on the same knots (no further
  refinement: planner.md's "about 1000 more evaluations");
- ``dp``, ``annealing``, ``genetic``, ``dual-annealing``: the baselines;
- ``collocation``: direct collocation by IPOPT (:mod:`planner.collocation`).

>>> sorted(METHOD_NAMES)[:3]
['annealing', 'collocation', 'dp']
>>> make_method("mdp+powell").name
'mdp+powell'
"""

from __future__ import annotations

import time

from planner.evaluation import Evaluator
from planner.names import METHOD_NAMES
from planner.optimizer import KnotRefinementOptimizer, MethodError, Optimizer, Powell, Result

__all__ = ["METHOD_NAMES", "Chain", "make_method"]


class Chain(Optimizer):
    """Several methods in turn, each starting from the previous result."""

    def __init__(self, name: str, steps: list[Optimizer]) -> None:
        self.name = name
        self.steps = steps

    def run(self, problem, *, representation=None, evaluator=None, initial=None) -> Result:
        ev = evaluator or Evaluator(problem)
        start = ev.evaluations
        t0 = time.perf_counter()
        results = []
        traj = initial
        for k, step in enumerate(self.steps):
            # a later Powell works on the previous result's own spline kind
            rep = representation if k == 0 else (
                getattr(traj, "kind", None) if isinstance(step, KnotRefinementOptimizer) else None)
            results.append(step.run(problem, representation=rep, evaluator=ev, initial=traj))
            traj = results[-1].trajectory
        first, last = results[0], results[-1]
        passes, grids = [], []
        for r in results:
            offset = len(grids)
            passes += [dict(p, method=r.method, grid=p.get("grid", 0) + offset)
                       for p in r.passes]
            grids += r.grid
        levels = [lv for r in results for lv in r.levels]
        return Result(self.name, last.representation, problem.name, first.initial, last.best,
                      last.trajectory, ev.evaluations - start, ev.calls, ev.cache_hits,
                      time.perf_counter() - t0, levels,
                      "; ".join(f"{r.method}: {r.stopped}" for r in results), passes, grids,
                      first.initial_trajectory)


def _ints(value, name) -> list[int] | None:
    """None, an int, a sequence of ints or a text "3,5" as a list of ints."""
    if value is None:
        return None
    items = value.split(",") if isinstance(value, str) else (
        [value] if isinstance(value, int) else list(value))
    try:
        return [int(v) for v in items]
    except ValueError:
        raise MethodError(f"{name}: expected whole numbers separated by commas, "
                          f"got {value!r}") from None


def make_method(name: str, *, max_evaluations: int | None = None, stages=None, points=None,
                spacing: float | None = None, terminal_points: int | None = None,
                terminal_spacing: float | None = None, phase_points: int | None = None,
                phase_spacing: float | None = None, tessellation: str = "1d",
                axis_device: str = "curved", seed: int = 0, warm_start=None,
                phase_timing: str = "stretch") -> Optimizer:
    """The method of that name with the command line's options (None: the
    method's default, planner.md's reference values)."""
    if name not in METHOD_NAMES:
        raise MethodError(f"unknown method {name!r}; the methods are {', '.join(METHOD_NAMES)}")
    stages_l = _ints(stages, "--stages")
    points_l = _ints(points, "--points")
    time_kw = {"max_evaluations": max_evaluations}
    if stages_l is not None:
        time_kw["stages"] = stages_l if len(stages_l) > 1 else stages_l[0]
    if points_l is not None:
        time_kw["points"] = points_l if len(points_l) > 1 else points_l[0]
    if spacing is not None:
        time_kw["spacing"] = float(spacing)
    if terminal_points is not None:
        time_kw["terminal_points"] = int(terminal_points)
    if terminal_spacing is not None:
        time_kw["terminal_spacing"] = float(terminal_spacing)
    phase_kw = {"max_evaluations": max_evaluations, "tessellation": tessellation,
                "axis_device": axis_device, "timing": phase_timing}
    if phase_points is not None:
        phase_kw["points"] = int(phase_points)
    if phase_spacing is not None:
        phase_kw["spacing"] = float(phase_spacing)
    try:
        # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
        from planner.baselines import Annealing, DifferentialEvolution, DualAnnealing, FullDp
        from planner.mdp_phase import MdpPhase
        from planner.mdp_time import MdpTime

        if name == "powell":
            return Powell(max_evaluations=max_evaluations)
        if name == "collocation":
            # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
            from planner.collocation import Collocation

            return Collocation(warm_start=warm_start, max_evaluations=max_evaluations)
        if name == "mdp-time":
            return MdpTime(**time_kw)
        if name == "mdp-phase":
            return MdpPhase(**phase_kw)
        if name == "mdp-time+phase":
            return Chain(name, [MdpTime(**time_kw), MdpPhase(**phase_kw)])
        if name == "mdp+powell":
            return Chain(name, [MdpTime(**time_kw),
                                Powell(max_evaluations=max_evaluations, refine=False)])
        if name == "dp":
            return FullDp(**time_kw)
        global_kw = {"max_evaluations": max_evaluations, "seed": seed}
        if name == "annealing":
            return Annealing(**global_kw)
        if name == "genetic":
            return DifferentialEvolution(**global_kw)
        return DualAnnealing(**global_kw)
    except MethodError:
        raise
    except ValueError as exc:
        raise MethodError(f"{name}: {exc}") from None
