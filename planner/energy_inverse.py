"""Energy by inverse dynamics: the trajectory is assumed followed exactly.

Joint torques from pinocchio's RNEA at every sample (one batched call), then
the drive equations of :mod:`planner.drive_model`. Used for the generic
three-link arm (linear amplifiers) and available for the V15 (PWM).

Samples: ``samples`` points uniform in time over the motion, plus both
one-sided limits at every knot of a time-domain spline (its acceleration may
jump there), trapezoidal rule; accelerations are the trajectory's own (exact
for the time-domain splines; from the sampled velocities for phase-space
curves).

>>> from planner.splines import c2_cubic
>>> from planner.trajectory import TimeDomainTrajectory
>>> model = InverseDynamicsModel("three-link")
>>> traj = TimeDomainTrajectory(c2_cubic([0, 1], [[0, 0, 0], [0.8, 0.8, -0.8]]), 10.0)
>>> r = model.evaluate(traj)
>>> r.admissible, r.quantity, round(r.peak, 2) < 5.0
(True, 'torque', True)
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from planner.drive_model import MEASURES, DriveModel
from planner.energy import EnergyResult
from planner.trajectory import integration_samples
from robot_model.parameters import Robot, load_robot
from robot_model.pinocchio_model import PinocchioArm

__all__ = ["InverseDynamicsModel", "default_quantity"]


def default_quantity(robot: Robot) -> str:
    """The limited quantity of a robot: armature current for PWM drives (the
    V15's 18.2 A), motor torque for the linear ones (the generic arm's 5 N m)."""
    return "current" if robot.drives.amplifier == "pwm" else "torque"


class InverseDynamicsModel:
    """Inverse-dynamics energy of one robot.

    :param samples: points in time over the motion.
    :param measure: which energy is the result: "supply" (positive part of
        supply power, the default), "net", "copper" or "measured".
    :param include_quiescent: add the bridges' no-load loss.
    :param quantity: limited quantity ("torque" or "current"); default from
        the amplifier kind.
    :param limit: its limit; default the robot's (tau_max or i_max).
    """

    name = "inverse"

    def __init__(self, robot: str | Robot, samples: int = 401, measure: str = "supply",
                 include_quiescent: bool = False, quantity: str | None = None,
                 limit: float | None = None) -> None:
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        if measure not in MEASURES:
            raise ValueError(f"energy measure {measure!r} is not one of {', '.join(MEASURES)}")
        if int(samples) < 3:
            raise ValueError("inverse dynamics needs at least 3 samples")
        self.samples = int(samples)
        self.measure = measure
        self.include_quiescent = include_quiescent
        self.quantity = quantity or default_quantity(self.robot)
        d = self.robot.drives
        if limit is None:
            limit = float(np.min(d.tau_max)) if self.quantity == "torque" else float(d.i_max)
        self.limit = float(limit)
        self.arm = PinocchioArm(self.robot)
        self.drives = DriveModel(self.robot)
        self._pool = pin.ModelPool(self.arm.model, 1) if hasattr(pin, "rneaInParallel") else None

    def joint_torques(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """RNEA at every sample (N, J) -> (N, J)."""
        if self._pool is not None:
            tau = np.zeros((q.shape[1], q.shape[0]), order="F")
            pin.rneaInParallel(1, self._pool, np.asfortranarray(q.T), np.asfortranarray(qd.T),
                               np.asfortranarray(qdd.T), tau)
            return tau.T
        m, data = self.arm.model, self.arm.data
        return np.array([pin.rnea(m, data, q[k], qd[k], qdd[k]) for k in range(q.shape[0])])

    def evaluate(self, trajectory) -> EnergyResult:
        s = integration_samples(trajectory, self.samples)
        tau = self.joint_torques(s.q, s.qd, s.qdd)
        run = self.drives.run(s.t, s.qd, s.qdd, tau)
        energy = run.energy(self.measure)
        if self.include_quiescent:
            energy += run.quiescent_J
        peak = run.peak_torque if self.quantity == "torque" else run.peak_current
        values = np.abs(run.torque if self.quantity == "torque" else run.current)
        if self.quantity == "torque":
            over = values > self.limit
        else:
            over = values >= self.limit
        headroom = self.drives.headroom(run)
        reason = None
        if over.any():
            k, j = np.unravel_index(int(np.argmax(values)), values.shape)
            reason = (f"peak motor {self.quantity} {peak:.4g} reaches the limit {self.limit:.4g} "
                      f"(joint {j + 1} at t = {s.t[k]:.4g} s)")
        elif headroom.min() < 0.0:
            k, j = np.unravel_index(int(np.argmin(headroom)), headroom.shape)
            reason = (f"joint {j + 1} needs {self.drives.E - headroom[k, j]:.4g} V of the "
                      f"{self.drives.E:g} V supply at t = {s.t[k]:.4g} s (back-EMF "
                      f"{self.drives.K_m[j] * run.omega[k, j]:.4g} V at motor speed "
                      f"{run.omega[k, j]:.4g} rad/s, current {run.current[k, j]:.4g} A)")
        admissible = reason is None
        figures = {
            "supply_J": run.supply_J, "net_J": run.net_J, "copper_J": run.copper_J,
            "measured_J": run.measured_J, "quiescent_J": run.quiescent_J,
            "peak_torque_Nm": run.peak_torque, "peak_current_A": run.peak_current,
            "least_voltage_headroom_V": float(headroom.min()) if headroom.size else None,
            "supply_per_joint_J": run.supply_per_joint_J.tolist(),
            "copper_per_joint_J": run.copper_per_joint_J.tolist(),
        }
        return EnergyResult(energy, bool(admissible), float(trajectory.duration), self.quantity,
                            float(peak), self.limit, figures, reason)
