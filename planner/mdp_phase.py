"""Modified dynamic programming in phase space (planner.md).

Each joint has its own stages, one per user control vertex; the end stages
are fixed (one point each). A pass optimises one joint at a time over its
own grid with the others fixed: the energy of the current trajectory is
known (the cache holds it), then backwards from stage N_i - 2 every point's
best trajectory through the next stage's points and their links, the best
propagated to stage 0, the links traced forward and adopted as the new
zeroth vertices (:func:`planner.mdp.backward_pass`); next joint. Cost per
pass, sum over joints of Q (N_i - 3)(Q - 1) + (Q - 1).

Tessellation and clipping: :func:`planner.grid.tessellate` (one-dimensional
along the perpendicular to the neighbours' chord, crossings along the theta
axis; two-dimensional as an option), clipped by :func:`planner.grid.region`.
Between passes the grid is rebuilt around the new zeroth vertices (the
shift) and its spacing divided by ``tighten`` (5 in the reference runs) when
the optimum passed through the zeroth points (:class:`planner.grid.PassSchedule`).

Start: the problem's control vertices, or, given a time-domain trajectory
(or a problem without vertices), vertices derived from it
(:func:`planner.phase_start.phase_start`). Trajectories are sampled for the
energy at the controller period (:mod:`planner.phase_stages`).

>>> from planner.problem import load_problem
>>> r = MdpPhase(max_passes=1).run(load_problem("single-link-min-energy"))
>>> r.representation, r.best.cost < r.initial.cost
('phase', True)
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from planner.bspline import PhaseTrajectory
from planner.evaluation import Evaluator
from planner.grid import PassSchedule, tessellate
from planner.mdp import BudgetExhausted, backward_pass, pass_trajectories
from planner.optimizer import Optimizer, Result
from planner.phase_stages import (
    AXIS_DEVICES,
    TIMINGS,
    crossings,
    joint_curve,
    phase_trajectory,
    user_vertices,
)
from planner.phase_start import phase_start_vertices
from planner.trajectory import TimeDomainTrajectory

__all__ = ["MdpPhase", "initial_vertices"]


def initial_vertices(problem, initial=None, **start_options) -> tuple[np.ndarray, ...]:
    """The user vertices to start from: given ones, those of a phase-space
    trajectory, those derived from a time-domain trajectory, the problem's
    [phase] vertices, or those derived from its initial knots."""
    if initial is None:
        if problem.phase_vertices is not None:
            return tuple(np.asarray(v, float).copy() for v in problem.phase_vertices)
        initial = problem.initial_time_domain()
    if isinstance(initial, TimeDomainTrajectory):
        start_options.setdefault("axis_fraction", problem.axis_fraction)
        start_options.setdefault("points_per_segment", problem.points_per_segment)
        return phase_start_vertices(initial, **start_options)
    if isinstance(initial, PhaseTrajectory):
        return user_vertices(initial)
    return tuple(np.asarray(v, float).copy() for v in initial)


class MdpPhase(Optimizer):
    """Phase-space MDP, per joint.

    :param points: Q, points per intermediate stage (odd); with the
        two-dimensional tessellation Q x Q.
    :param spacing: delta (theta rad / thetadot rad/s), 0.1 in the reference.
    :param tighten: spacing divisor between passes (5 in the reference).
    :param tessellation: "1d" (perpendicular line) or "2d".
    :param margin: clipping margin (fraction of the half gap to a
        neighbour, and of the distance to the axis).
    :param rel_tol, patience, max_passes, min_spacing, max_evaluations: as
        for :class:`~planner.mdp_time.MdpTime`.
    :param sample_period: energy sampling (default the problem's period).
    :param axis_device: how curves meet the axis, "curved" (finite
        acceleration, the default) or "flat" (planner.md's zero-curvature
        device); see :mod:`planner.phase_stages`.
    :param axis_offset: the curved device's neighbour offset (fraction of the
        gap to the nearer neighbouring stage).
    :param timing: free-time problems only: "stretch" (the default: every
        joint scaled to the slowest joint's time) or "own" (every joint on
        its own time, resting at its end state once it arrives); see
        :class:`planner.phase_stages.PeriodSampledPhaseTrajectory`.
    :param joint_order: the order of the joints within a pass (numbers from
        1; default 1, 2, ..., planner.md does not say).
    :param start_options: passed to the time-domain starter.
    """

    name = "mdp-phase"

    def __init__(self, points: int = 3, spacing: float = 0.1, tighten: float = 5.0,
                 tessellation: str = "1d", margin: float = 0.1, rel_tol: float = 0.01,
                 patience: int = 1, max_passes: int = 30, min_spacing: float = 1e-5,
                 max_evaluations: int | None = None, sample_period: float | None = None,
                 axis_device: str = "curved", axis_offset: float = 1.0 / 6.0,
                 timing: str = "stretch", joint_order: Sequence[int] | None = None,
                 **start_options) -> None:
        if tessellation not in ("1d", "2d"):
            raise ValueError(f"tessellation {tessellation!r} is not '1d' or '2d'")
        if tighten <= 1.0:
            raise ValueError(f"tighten factor must exceed 1, got {tighten}")
        self.points = int(points)
        self.spacing = float(spacing)
        self.tighten = float(tighten)
        self.tessellation = tessellation
        self.margin = float(margin)
        self.rel_tol = float(rel_tol)
        self.patience = int(patience)
        self.max_passes = int(max_passes)
        self.min_spacing = float(min_spacing)
        self.max_evaluations = max_evaluations
        self.sample_period = sample_period
        if axis_device not in AXIS_DEVICES:
            raise ValueError(f"axis device {axis_device!r} is not one of {', '.join(AXIS_DEVICES)}")
        self.axis_device = axis_device
        self.axis_offset = float(axis_offset)
        if timing not in TIMINGS:
            raise ValueError(f"phase timing {timing!r} is not one of {', '.join(TIMINGS)}")
        self.timing = timing
        self.joint_order = None if joint_order is None else [int(j) for j in joint_order]
        self.start_options = dict(start_options, axis_device=axis_device,
                                  axis_offset=self.axis_offset)
        tessellate([(0.0, 0.0), (0.5, 1.0), (1.0, 0.0)], 1, 0.1, self.points)  # checks Q

    def run(self, problem, *, representation=None, evaluator=None, initial=None) -> Result:
        if representation not in (None, "phase"):
            raise ValueError(f"{self.name} works on phase-space vertices, not {representation!r}")
        ev = evaluator or Evaluator(problem)
        order = list(range(1, problem.n_joints + 1)) if self.joint_order is None \
            else self.joint_order
        if sorted(order) != list(range(1, problem.n_joints + 1)):
            raise ValueError(f"joint order {order} is not an order of joints 1 .. "
                             f"{problem.n_joints}")
        start_count = ev.evaluations
        max_eval = (problem.tolerances.max_evaluations if self.max_evaluations is None
                    else int(self.max_evaluations))
        t0 = time.perf_counter()
        initial_eval = ev.evaluate(initial) if initial is not None else None
        vertices = list(initial_vertices(problem, initial, **self.start_options))
        traj = phase_trajectory(problem, vertices, sample_period=self.sample_period,
                                device=self.axis_device, axis_offset=self.axis_offset,
                                timing=self.timing)
        start_traj = traj
        f = ev.evaluate(traj).cost
        if initial_eval is None:
            initial_eval = ev.evaluate(traj)
        curves = list(traj.curves)
        delta = self.spacing
        grid = {"kind": "phase", "method": self.name, "tessellation": self.tessellation,
                "points_per_stage": self.points if self.tessellation == "1d"
                else self.points ** 2,
                "spacing": delta, "tighten_factor": self.tighten, "margin": self.margin,
                "stages_per_joint": [int(v.shape[0]) for v in vertices],
                "crossings_per_joint": [int(crossings(v).sum()) for v in vertices],
                "initial_vertices": [v.tolist() for v in vertices],
                "sample_period_s": traj.sample_period, "axis_device": self.axis_device,
                "axis_offset": self.axis_offset, "timing": self.timing, "joint_order": order,
                "trajectories_per_pass": sum(
                    pass_trajectories([1] + [self.points] * (v.shape[0] - 2) + [1]) - 1
                    for v in vertices if v.shape[0] > 2) if self.tessellation == "1d" else None}
        passes: list[dict] = []
        schedule = PassSchedule(self.rel_tol, self.patience)

        def budget_check(trajs):
            if ev.evaluations - start_count + ev.pending(trajs) > max_eval:
                raise BudgetExhausted

        stopped = "pass limit"
        pass_no = 0
        for pass_no in range(1, self.max_passes + 1):
            f_pass = f
            any_moved = False
            try:
                for i in (j - 1 for j in order):
                    V = vertices[i]
                    if V.shape[0] < 3 or curves[i].stationary:
                        continue
                    t_joint = time.perf_counter()
                    e_joint = ev.evaluations
                    pts = [[V[0]]] + [tessellate(V, j, delta, self.points, self.tessellation,
                                                 self.margin)
                                      for j in range(1, V.shape[0] - 1)] + [[V[-1]]]

                    def build(choice, i=i, pts=pts):
                        Vc = np.array([pts[j][c] for j, c in enumerate(choice)])
                        cs = list(curves)
                        cs[i] = joint_curve(problem, Vc, self.axis_device, self.axis_offset)
                        return _with_curves(traj, cs)

                    out = backward_pass([len(p) for p in pts], build, ev, budget_check)
                    moved = out.cost < f and any(c != 0 for c in out.choice)
                    f_before = f
                    if moved:
                        vertices[i] = np.array([pts[j][c] for j, c in enumerate(out.choice)])
                        curves[i] = joint_curve(problem, vertices[i], self.axis_device,
                                                self.axis_offset)
                        traj = _with_curves(traj, curves)
                        f = out.cost
                    any_moved = any_moved or moved
                    passes.append({
                        "pass": pass_no, "grid": 0, "kind": "phase", "joint": i + 1,
                        "cost_before": f_before, "cost": f,
                        "energy_J": ev.evaluate(traj).result.energy_J,
                        "evaluations": ev.evaluations - e_joint,
                        "trajectories": out.trajectories - 1, "spacing": delta,
                        "moved": bool(moved), "action": "",
                        "wall_s": time.perf_counter() - t_joint})
            except BudgetExhausted:
                stopped = "evaluation budget"
                break
            action = schedule.decide(f_pass, f, any_moved)
            if passes:
                passes[-1]["action"] = action
            if action == "stop":
                stopped = "converged"
                break
            if action == "tighten":
                delta /= self.tighten
                if delta < self.min_spacing:
                    stopped = "spacing limit"
                    break
        grid["final_spacing"] = delta
        grid["final_vertices"] = [v.tolist() for v in vertices]
        best = ev.evaluate(traj)
        return Result(self.name, "phase", problem.name, initial_eval, best, traj,
                      ev.evaluations - start_count, ev.calls, ev.cache_hits,
                      time.perf_counter() - t0, [], stopped, passes, [grid], start_traj)


def _with_curves(traj, curves):
    """The same trajectory type and timing with other curves."""
    return type(traj)(tuple(curves), traj.prescribed, traj.sample_period, traj.timing)
