"""The energy a model predicts for a setpoint file: its lines replayed through
the planner's closed-loop model (PI controller and plant FMU, the timing of
:mod:`station.direct_loop`, over the energy window of :mod:`planner.move_end`)
built on a chosen robot - ``v15 validate --robot``
and the report's identified-model column. On the robot the file was planned
for it is the file's own ``energy_estimate_J``.
"""

from __future__ import annotations

import numpy as np

from controller.pi_law import PiGains
from planner.energy_closed_loop import ClosedLoopModel
from planner.move_end import header_allowance
from planner.robot_choice import resolve_robot

__all__ = ["predicted_energy"]


def predicted_energy(setpoints, robot, settle_s: float | None = None) -> float:
    """Energy (J) over the file's window - its span, (lines - 1) periods from
    rest at its first line, then ``settle_s`` holding its last line (default:
    the header's ``settle_s``, else the robot's allowance) - on ``robot`` (a
    name of robots.toml, a robot file or a Robot)."""
    r = robot if not isinstance(robot, str) else resolve_robot(robot)
    if settle_s is None:
        settle_s, _ = header_allowance(setpoints.header, r)
    model = ClosedLoopModel(r, PiGains(period=float(setpoints.period)), settle_s)
    try:
        run = model.run_setpoints(model.window_rows(np.asarray(setpoints.q, float)))
        return float(run.energy_total[-1] - run.energy_total[0])
    finally:
        model.close()
