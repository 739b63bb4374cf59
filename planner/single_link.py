"""The single-link test arm's models (plant.md): 1 m link, point mass at the
tip, no gravity, direct drive, so the joint torque is tau = m l^2 thetaddot.

Two idealised actuators:

- "A1" consumes energy all the time: the cost is the motion time (the model
  reports no energy);
- "B2" consumes energy only for positive work: energy = integral of
  max(0, tau * thetadot) dt.

Admissible while |tau| <= tau_max (30 N m).

>>> from planner.splines import c2_cubic
>>> from planner.trajectory import TimeDomainTrajectory
>>> traj = TimeDomainTrajectory(c2_cubic([0, 1], [[0.0], [1.57]]), 1.0)
>>> r = SingleLinkModel("single-link", "B2").evaluate(traj)
>>> round(r.energy_J, 3), round(0.5 * (1.5 * 1.57) ** 2, 3)   # kinetic energy at mid-move
(2.773, 2.773)
"""

from __future__ import annotations

import numpy as np

from planner.drive_model import trapezoid
from planner.energy import EnergyResult
from planner.trajectory import integration_samples
from robot_model.parameters import SingleLinkArm, load_robot

__all__ = ["ACTUATORS", "SingleLinkModel"]

ACTUATORS = ("A1", "B2")


class SingleLinkModel:
    """Energy/time model of the single-link arm with actuator A1 or B2."""

    name = "single-link"
    quantity = "torque"

    def __init__(self, arm: str | SingleLinkArm = "single-link", actuator: str = "B2",
                 samples: int = 401, limit: float | None = None) -> None:
        self.arm = load_robot(arm) if isinstance(arm, str) else arm
        if not isinstance(self.arm, SingleLinkArm):
            raise ValueError(f"robot {self.arm.name!r} is not a single-link arm")
        if actuator not in ACTUATORS:
            raise ValueError(f"actuator {actuator!r} is not one of {', '.join(ACTUATORS)}")
        self.actuator = actuator
        self.samples = int(samples)
        self.limit = float(self.arm.tau_max if limit is None else limit)

    def evaluate(self, trajectory) -> EnergyResult:
        s = integration_samples(trajectory, self.samples)
        tau = self.arm.inertia * s.qdd[:, 0]
        power = tau * s.qd[:, 0]
        work = trapezoid(np.maximum(0.0, power), s.t)
        peak = float(np.max(np.abs(tau)))
        admissible = peak <= self.limit
        energy = work if self.actuator == "B2" else None
        figures = {"positive_work_J": work, "peak_torque_Nm": peak,
                   "net_work_J": trapezoid(power, s.t)}
        reason = None if admissible else f"peak torque {peak:.4g} exceeds {self.limit:g} N m"
        return EnergyResult(energy, admissible, float(trajectory.duration), "torque", peak,
                            self.limit, figures, reason)
