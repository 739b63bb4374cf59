"""The energy a model predicts for a setpoint file: its lines replayed through
the planner's closed-loop model (PI controller and plant FMU, the timing of
:mod:`station.direct_loop`) built on a chosen robot - ``v15 validate --robot``
and the report's identified-model column. On the robot the file was planned
for it is the file's own ``energy_estimate_J``.
"""

from __future__ import annotations

import numpy as np

from controller.pi_law import PiGains
from planner.energy_closed_loop import ClosedLoopModel
from planner.robot_choice import resolve_robot

__all__ = ["predicted_energy"]


def predicted_energy(setpoints, robot) -> float:
    """Energy (J) of the file's span, (lines - 1) periods from rest at its
    first line, on ``robot`` (a name of robots.toml, a robot file or a Robot)."""
    r = robot if not isinstance(robot, str) else resolve_robot(robot)
    model = ClosedLoopModel(r, PiGains(period=float(setpoints.period)))
    try:
        run = model.run_setpoints(np.asarray(setpoints.q, float)[:-1])
        return float(run.energy_total[-1] - run.energy_total[0])
    finally:
        model.close()
