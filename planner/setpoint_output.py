"""A planned trajectory as a setpoint file (docs/setpoint_files.md): its
lines at the problem's period and the header that says what it is - the
model's energy over the energy window, the settling allowance it counted,
the move's end, the method. One writer for ``v15 plan --out`` and the
report's rows, and the reader that turns such a file back into a
trajectory of the problem (``v15 evaluate --setpoints``, collocation's
``--warm-start``)."""

from __future__ import annotations

import datetime as _dt

import numpy as np

from controller.setpoint_file import read_setpoints, write_setpoints
from planner.splines import c1_cubic
from planner.trajectory import SampledTrajectory, TimeDomainTrajectory
from v15base.errors import UserError

__all__ = ["read_planned", "setpoint_header", "write_planned"]


def setpoint_header(problem, trajectory, evaluation, method: str, representation: str,
                    evaluations: int, created_by: str, extra: dict | None = None) -> dict:
    """The header of a planned trajectory's setpoint file (``extra``: further
    keys, after the method's)."""
    r = evaluation.result
    header = {
        "robot": problem.robot_name, "period_s": problem.energy.period,
        "energy_estimate_J": r.energy_J, "cost": evaluation.cost,
        "duration_s": trajectory.duration, "admissible": evaluation.admissible,
    }
    fig = r.figures or {}
    if "settle_s" in fig:
        # the closed loop: the window the estimate counts and how the move ended
        end = fig.get("move_end") or {}
        header["settle_s"] = fig["settle_s"]
        header["window_s"] = fig.get("window_s")
        if end.get("settling_time_s") is not None:
            header["settling_time_s"] = end["settling_time_s"]
    if evaluation.reason:
        header["reason"] = evaluation.reason
    header.update({"energy_model": problem.energy.model, "representation": representation,
                   "method": method, "evaluations": int(evaluations), **(extra or {}),
                   "created_by": created_by,
                   "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
                   "problem": problem.header()})
    return {k: v for k, v in header.items() if v is not None}


def write_planned(path, problem, trajectory, evaluation, method: str, representation: str,
                  evaluations: int, created_by: str, extra: dict | None = None) -> None:
    """Write the trajectory's setpoint file with :func:`setpoint_header`."""
    sp = trajectory.setpoints(problem.energy.period)
    write_setpoints(path, sp.t, sp.q, sp.qd,
                    setpoint_header(problem, trajectory, evaluation, method, representation,
                                    evaluations, created_by, extra))


def read_planned(path, problem, samples: bool = False):
    """A setpoint file (any method's result) as a trajectory of the problem,
    checked against its robot and joints. ``samples=False``: a C1 cubic
    through the lines (their angles and speeds; collocation's guess).
    ``samples=True``: the lines themselves as a
    :class:`~planner.trajectory.SampledTrajectory`, each line's acceleration
    the central difference of the file's speeds (no interpolant's overshoot
    between the lines), which the energy models integrate line by line
    (``v15 evaluate --setpoints``)."""
    sp = read_setpoints(path, problem.robot_name)
    if sp.q.shape[1] != problem.n_joints:
        raise UserError(f"{path}: {sp.q.shape[1]} joints, problem {problem.name!r} has "
                        f"{problem.n_joints}")
    t = sp.t - sp.t[0]
    T = float(t[-1])
    if T <= 0:
        raise UserError(f"{path}: the file spans no time")
    qd = sp.qd if sp.qd is not None else np.gradient(sp.q, t, axis=0)
    if not samples:
        return TimeDomainTrajectory(c1_cubic(t / T, sp.q, qd * T), T)
    # the accelerations: central differences of the file's speeds (exact speeds of the
    # trajectory written; the angles' second differences smear a spline's jumps in
    # acceleration and mispriced phase-space results by up to 5 %)
    qd = np.asarray(qd, float)
    qdd = np.gradient(qd, t, axis=0) if len(t) > 1 else np.zeros_like(qd)
    return SampledTrajectory(t, np.asarray(sp.q, float), qd, qdd)
