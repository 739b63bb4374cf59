"""The file planner: replays a preplanned setpoint file (the off-line
planner's output, docs/setpoint_files.md), one line per planner period.

The file is read and checked by :func:`controller.setpoint_file.read_setpoints`
(missing column, time not advancing by the period, NaN, wrong joint count, a
step the joints cannot follow - refused naming the line) before anything
moves; the planner adds that the file's period must be whole milliseconds
(the planner task's period) and that its first line is a step the joints can
follow from where the arm is held. After the last line it holds the last
line and reports ``finished``.
"""

from __future__ import annotations

import numpy as np

from controller.processes.cpu1.path_planner import Planner, PlannerLimits, Setpoint
from controller.setpoint_file import read_setpoints
from v15base.errors import UserError

__all__ = ["FilePlanner", "load_setpoint_file"]


def load_setpoint_file(path, robot: str = "v15", controller_period_ms: int = 10):
    """The checked setpoint file and its period in whole ms (UserError naming
    the file and the line otherwise); its steps follow the rule of
    controller.follow_limits at the controller period."""
    sp = read_setpoints(path, robot=robot, controller_period_s=controller_period_ms / 1000.0)
    period_ms = sp.period * 1000.0
    if abs(period_ms - round(period_ms)) > 1e-6 or round(period_ms) < 1:
        raise UserError(f"{path}: period {sp.period:g} s is not a whole number of milliseconds "
                        "(the planner task runs on the 1 ms time stamp)")
    if sp.q.shape[1] != 3:
        raise UserError(f"{path}: {sp.q.shape[1]} joints, the controller drives 3")
    return sp, int(round(period_ms))


class FilePlanner(Planner):
    name = "file"

    def __init__(self, limits: PlannerLimits, path, robot: str = "v15") -> None:
        super().__init__(limits)
        self.path = str(path)
        self.file, self.period_ms = load_setpoint_file(
            path, robot, getattr(limits, "controller_period_ms", 10))
        if self.period_ms != limits.period_ms:
            raise UserError(f"{path}: period {self.period_ms} ms differs from the planner period "
                            f"{limits.period_ms} ms")
        for k, q in enumerate(self.file.q):
            try:
                limits.check(q, "setpoint")
            except UserError as exc:
                raise UserError(f"{path}: data row {k + 1}: {exc}") from None
        self.row = 0
        self.t0 = 0

    @property
    def rows(self) -> int:
        return len(self.file.t)

    def start(self, t_ms: int, q) -> None:
        self.limits.check_step(q, self.file.q[0], f"{self.path}: first line from the held posture")
        self.row = 0
        self.t0 = int(t_ms)

    def setpoint(self, t_ms: int) -> Setpoint:
        k = min(self.row, self.rows - 1)
        qd = None if self.file.qd is None else self.file.qd[k]
        info = {"row": k + 1, "file_t": float(self.file.t[k])}
        if self.row >= self.rows:
            qd = np.zeros(3)
            info["finished"] = True
        self.row += 1
        return Setpoint(np.asarray(self.file.q[k], float), qd, info)

    @property
    def finished(self) -> bool:
        return self.row >= self.rows

    def parameters(self) -> dict:
        return {"setpoints": self.path, "rows": self.rows, "row": min(self.row, self.rows),
                "period_ms": self.period_ms}
