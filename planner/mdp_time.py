"""Modified dynamic programming in the time domain (planner.md).

N stages in scaled time, tau_j = j / (N - 1): stage 0 is the start, stage
N-1 the terminal stage (M time-scale points, or one when the time is
fixed); every intermediate stage has Q^P points (Q angles per joint, the
zeroth point being the current trajectory). The trajectory through a grid
point is the C2 cubic through the zeroth points of the earlier stages, that
point and the continuation already linked from the later stages
(:func:`planner.mdp.backward_pass`). Only angles are tessellated.

Passes (:class:`planner.grid.PassSchedule`): after each pass the optimum
becomes the new zeroth point (the grid shifts; on a lattice, so points met
again are answered by the cache); when the optimum goes through the zeroth
points, or a pass gains less than the tolerance, the spacing is divided by
``tighten`` (2: halved, as in the reference runs); the passes stop when a
whole spacing level gains less than ``rel_tol`` (1 %).

Stage insertion (:func:`insert_stages`): a C2 cubic on N knots is also a C2
cubic spline on any finer knot set containing them, and the clamped
interpolant is unique, so new stages whose zeroth points are the curve's own
values leave the trajectory unchanged (three stages to five, as in the V15
runs).

>>> from planner.problem import load_problem
>>> r = MdpTime(stages=3, points=3, max_passes=2).run(load_problem("single-link-min-energy"))
>>> r.best.cost < r.initial.cost, [p["trajectories"] for p in r.passes]
(True, [27, 27])
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from planner.evaluation import Evaluator
from planner.grid import Lattice, PassSchedule, offsets, stage_offsets
from planner.mdp import BudgetExhausted, backward_pass, pass_trajectories
from planner.optimizer import Optimizer, Result
from planner.splines import c2_cubic
from planner.trajectory import TimeDomainTrajectory

__all__ = ["MdpTime", "insert_stages", "stage_times"]


def stage_times(n_stages: int) -> np.ndarray:
    """Uniform stages in scaled time: 0, 1/(N-1), ..., 1."""
    if n_stages < 2:
        raise ValueError(f"need at least 2 stages (start and terminal), got {n_stages}")
    return np.linspace(0.0, 1.0, int(n_stages))


def insert_stages(traj: TimeDomainTrajectory, n_stages: int) -> TimeDomainTrajectory:
    """The trajectory as a C2 cubic on ``n_stages`` uniform stages.

    New stages take the curve's own values, which keeps the curve (and its
    energy) when its knots are among the new stages; a trajectory of another
    kind is replaced by the C2 cubic through its knot values (a different
    curve). Raises ValueError when the knots are not on the new stages.

    >>> t3 = TimeDomainTrajectory(c2_cubic([0, 0.5, 1], [[0.0], [-1.5], [0.0]]), 20.0)
    >>> insert_stages(t3, 5).spline.values[:, 0].round(6).tolist()
    [0.0, -0.75, -1.5, -0.75, 0.0]
    """
    sp = traj.spline
    if sp.kind != "c2":
        sp = c2_cubic(sp.tau, sp.values, sp.slopes[0], sp.slopes[-1])
        traj = TimeDomainTrajectory(sp, traj.omega)
    tau = stage_times(n_stages)
    if sp.tau.size == tau.size and np.array_equal(sp.tau, tau):
        return traj
    on_grid = [np.any(np.abs(tau - t) <= 1e-12) for t in sp.tau]
    if sp.tau.size > tau.size or not all(on_grid):
        raise ValueError(f"cannot insert stages: knots {sp.tau.tolist()} are not among "
                         f"{n_stages} uniform stages")
    values, _, _ = sp.evaluate(tau)
    for i, t in enumerate(sp.tau):
        values[int(np.argmin(np.abs(tau - t)))] = sp.values[i]   # old stages exactly
    return TimeDomainTrajectory(c2_cubic(tau, values, sp.slopes[0], sp.slopes[-1]), traj.omega)


def _per_run(value, n: int, name: str) -> list:
    seq = list(value) if isinstance(value, (list, tuple)) else [value] * n
    if len(seq) != n:
        raise ValueError(f"{name}: expected one value per stage count ({n}), got {len(seq)}")
    return seq


class MdpTime(Optimizer):
    """Time-domain MDP on C2 cubics.

    :param stages: stage count N, or a sequence (e.g. (3, 5)): one MDP run per
        entry, stages inserted in between without changing the trajectory.
        Default: the initial trajectory's knots, or 5 when it has no
        interior knot (three interior points per joint, as in the random
        start study).
    :param points: Q, angle points per joint and intermediate stage (odd);
        one per run, or a single value.
    :param spacing: angle spacing (rad); one per run, or a single value.
    :param terminal_points: M, time-scale points of the terminal stage
        (free-time problems; 1 point when the time is fixed).
    :param terminal_spacing: their spacing (s); default a tenth of the
        initial time scale (1 s for the three-link's 10 s, as in the reference).
    :param tighten: spacing divisor when the optimum stays at the zeroth points.
    :param rel_tol: relative gain that ends a spacing level / the passes.
    :param patience: spacing levels in a row gaining less than ``rel_tol``
        that stop the passes.
    :param max_passes: passes per run at most.
    :param min_spacing: stop once the angle spacing falls below (rad).
    :param max_evaluations: model runs at most (default: the problem's);
        a pass that would exceed it is not started.
    """

    name = "mdp-time"
    kind = "c2"

    def __init__(self, stages: int | Sequence[int] | None = None,
                 points: int | Sequence[int] = 3, spacing: float | Sequence[float] = 0.2,
                 terminal_points: int = 9, terminal_spacing: float | None = None, tighten: int = 2,
                 rel_tol: float = 0.01, patience: int = 1, max_passes: int = 50,
                 min_spacing: float = 1e-4, max_evaluations: int | None = None) -> None:
        self.stages = stages
        self.points = points
        self.spacing = spacing
        self.terminal_points = int(terminal_points)
        self.terminal_spacing = None if terminal_spacing is None else float(terminal_spacing)
        self.tighten = int(tighten)
        self.rel_tol = float(rel_tol)
        self.patience = int(patience)
        self.max_passes = int(max_passes)
        self.min_spacing = float(min_spacing)
        self.max_evaluations = max_evaluations
        offsets(self.terminal_points)
        for q in (points if isinstance(points, (list, tuple)) else [points]):
            offsets(int(q))
        if self.tighten < 2:
            raise ValueError(f"tighten factor must be an integer >= 2, got {tighten}")

    # ---- what a stage point is (overridden by full dynamic programming) ----

    def coordinates(self, traj: TimeDomainTrajectory) -> np.ndarray:
        """(N-2, D) stage coordinates of the intermediate stages: the angles."""
        return traj.spline.values[1:-1].copy()

    def coordinate_grid(self, n_joints: int, points: int, spacing: float):
        """(points per coordinate, step per coordinate)."""
        return [points] * n_joints, [spacing] * n_joints

    def build(self, problem, tau, coords: np.ndarray, omega: float) -> TimeDomainTrajectory:
        values = np.vstack([problem.q_start, coords, problem.q_end])
        sp = c2_cubic(tau, values, omega * problem.qd_start, omega * problem.qd_end)
        return TimeDomainTrajectory(sp, float(omega))

    def prepare(self, problem, traj: TimeDomainTrajectory, n_stages: int) -> TimeDomainTrajectory:
        return insert_stages(traj, n_stages)

    # ---- the run ----

    def _stage_counts(self, traj) -> list[int]:
        if self.stages is None:
            k = traj.spline.tau.size
            return [k if k >= 3 else 5]
        if isinstance(self.stages, (list, tuple)):
            return [int(s) for s in self.stages]
        return [int(self.stages)]

    def run(self, problem, *, representation=None, evaluator=None, initial=None) -> Result:
        if representation not in (None, self.kind):
            raise ValueError(f"{self.name} works on the {self.kind} representation, "
                             f"not {representation!r}")
        ev = evaluator or Evaluator(problem)
        start_count = ev.evaluations
        max_eval = (problem.tolerances.max_evaluations if self.max_evaluations is None
                    else int(self.max_evaluations))
        t0 = time.perf_counter()
        traj = initial if initial is not None else problem.initial_time_domain(self.kind)
        start_traj = traj
        initial_eval = ev.evaluate(traj)
        runs = self._stage_counts(traj)
        points = _per_run(self.points, len(runs), "points")
        spacing = _per_run(self.spacing, len(runs), "spacing")
        passes: list[dict] = []
        grids: list[dict] = []
        stopped = "converged"
        for n_stages, q, d in zip(runs, points, spacing):
            traj = self.prepare(problem, traj, n_stages)
            traj, stopped = self._run_grid(problem, ev, traj, n_stages, int(q), float(d),
                                           max_eval - (ev.evaluations - start_count),
                                           passes, grids)
            if stopped == "evaluation budget":
                break
        best = ev.evaluate(traj)
        return Result(self.name, self.kind, problem.name, initial_eval, best, traj,
                      ev.evaluations - start_count, ev.calls, ev.cache_hits,
                      time.perf_counter() - t0, [], stopped, passes, grids, start_traj)

    def _run_grid(self, problem, ev, traj, n_stages, q, spacing, budget, passes, grids):
        """Passes on one stage count; returns (trajectory, why it stopped)."""
        tau = stage_times(n_stages)
        P = problem.n_joints
        counts, steps = self.coordinate_grid(P, q, spacing)
        offs = stage_offsets(counts)
        lat = Lattice.around(self.coordinates(traj), steps)
        free = problem.free_time
        term_offs = offsets(self.terminal_points) if free else [0]
        t_space = (0.1 * float(traj.omega) if self.terminal_spacing is None
                   else self.terminal_spacing)
        w_lat = Lattice.around([float(traj.omega)], t_space)
        grid_index = len(grids)
        grid = {"kind": "time", "method": self.name, "stages": n_stages,
                "stage_tau": tau.tolist(), "points_per_joint": q,
                "points_per_stage": len(offs),
                "terminal_points": len(term_offs), "spacing_rad": spacing,
                "terminal_spacing_s": t_space if free else None,
                "tighten_factor": self.tighten,
                "trajectories_per_pass": pass_trajectories(
                    [1] + [len(offs)] * (n_stages - 2) + [len(term_offs)])}
        grid.update(self.grid_extra(counts, steps))
        grids.append(grid)
        start = ev.evaluations
        f = ev.evaluate(traj).cost
        schedule = PassSchedule(self.rel_tol, self.patience)
        off_arr = np.array(offs, dtype=np.int64)            # (S, D)

        def budget_check(trajs):
            if ev.evaluations - start + ev.pending(trajs) > budget:
                raise BudgetExhausted

        stopped = "pass limit"
        for _ in range(self.max_passes):
            t_pass = time.perf_counter()
            e_pass = ev.evaluations
            # stage points: rows (S, D) per intermediate stage
            pts = [lat.base[r] + (lat.center[r] + off_arr) * lat.step[r]
                   for r in range(n_stages - 2)]
            w_all = w_lat.base[0] + (w_lat.center[0] + np.array(term_offs)) * w_lat.step[0]
            keep = [i for i, w in enumerate(w_all) if w > 0.0]
            omegas = w_all[keep]
            w_offs = [term_offs[i] for i in keep]

            def build(choice):
                coords = (np.array([pts[j - 1][choice[j]] for j in range(1, n_stages - 1)])
                          .reshape(n_stages - 2, -1))
                return self.build(problem, tau, coords, omegas[choice[-1]])

            counts_pass = [1] + [len(offs)] * (n_stages - 2) + [len(omegas)]
            try:
                out = backward_pass(counts_pass, build, ev, budget_check)
            except BudgetExhausted:
                stopped = "evaluation budget"
                break
            moved = any(c != 0 for c in out.choice[1:])
            if out.cost < f:
                traj = build(out.choice)
                lat.shift(off_arr[list(out.choice[1:-1])].reshape(lat.center.shape))
                w_lat.shift([w_offs[out.choice[-1]]])
            else:
                moved = False          # a tie or worse: keep the current trajectory
            f_new = min(out.cost, f)
            action = schedule.decide(f, f_new, moved)
            passes.append({
                "pass": len(passes) + 1, "grid": grid_index, "kind": "time",
                "stages": n_stages, "cost_before": f, "cost": f_new,
                "energy_J": ev.evaluate(traj).result.energy_J,
                "evaluations": ev.evaluations - e_pass, "trajectories": out.trajectories,
                "spacing_rad": float(np.min(lat.step)),
                "terminal_spacing_s": float(w_lat.step[0]) if free else None,
                "moved": moved, "action": action, "wall_s": time.perf_counter() - t_pass})
            f = f_new
            if action == "stop":
                stopped = "converged"
                break
            if action == "tighten":
                lat.tighten(self.tighten)
                w_lat.tighten(self.tighten)
                if float(np.min(lat.step)) < self.min_spacing:
                    stopped = "spacing limit"
                    break
        grid["final_spacing_rad"] = float(np.min(lat.step))
        return traj, stopped

    def grid_extra(self, counts, steps) -> dict:
        return {}
