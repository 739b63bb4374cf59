"""A planned trajectory as a setpoint file (docs/setpoint_files.md): its
lines at the problem's period and the header that says what it is - the
model's energy over the energy window, the settling allowance it counted,
the move's end, the method. One writer for ``v15 plan --out`` and the
report's rows."""

from __future__ import annotations

import datetime as _dt

from controller.setpoint_file import write_setpoints

__all__ = ["setpoint_header", "write_planned"]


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
