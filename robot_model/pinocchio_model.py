"""The arm as a pinocchio model, built from the same parameters as the FMU:
the independent dynamics library for cross-checks, inverse dynamics in the
planner and inverse kinematics.

>>> arm = PinocchioArm("v15")
>>> arm.tip_position([0.7853, -0.7853, -0.524]).round(2).tolist()
[0.94, 0.68, 1.02]
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robot_model.parameters import Robot, inertia_matrix, load_robot

__all__ = ["PinocchioArm", "build_model", "rpy_matrix"]


def rpy_matrix(rpy) -> np.ndarray:
    """Rotation for roll, pitch, yaw about fixed X, Y, Z (same as the C code)."""
    return pin.rpy.rpyToMatrix(float(rpy[0]), float(rpy[1]), float(rpy[2]))


def build_model(robot: Robot) -> pin.Model:
    """pinocchio Model: three revolute-Z joints with the robot's placements and
    link inertias; a frame "tool" at the tool point. Rotor inertias are not in
    it (they act on the motor side, see :meth:`PinocchioArm.motor_mass_matrix`)."""
    model = pin.Model()
    model.gravity = pin.Motion(np.asarray(robot.gravity, dtype=float), np.zeros(3))
    parent = 0
    kin, links = robot.kinematics, robot.links
    for j in range(3):
        placement = pin.SE3(rpy_matrix(kin.joint_rpy[j]), np.asarray(kin.joint_xyz[j], float))
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{j + 1}")
        inertia = pin.Inertia(
            float(links.mass[j]), np.asarray(links.com[j], float),
            inertia_matrix(links.inertia[j]),
        )
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        parent = jid
    model.addFrame(
        pin.Frame("tool", parent, 0, pin.SE3(np.eye(3), np.asarray(kin.tool_xyz, float)),
                  pin.FrameType.OP_FRAME)
    )
    return model


class PinocchioArm:
    """Dynamics and kinematics of one robot through pinocchio."""

    def __init__(self, robot: str | Robot = "v15") -> None:
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.model = build_model(self.robot)
        self.data = self.model.createData()
        self.tool = self.model.getFrameId("tool")
        T = self.robot.drives.motor_to_joint
        self._T = np.asarray(T, float)

    def mass_matrix(self, q) -> np.ndarray:
        M = pin.crba(self.model, self.data, np.asarray(q, float))
        return np.triu(M) + np.triu(M, 1).T

    def rnea(self, q, qd, qdd) -> np.ndarray:
        return pin.rnea(self.model, self.data, np.asarray(q, float), np.asarray(qd, float),
                        np.asarray(qdd, float)).copy()

    def bias(self, q, qd) -> np.ndarray:
        """C(q, qd) qd + g(q)."""
        return pin.nonLinearEffects(self.model, self.data, np.asarray(q, float),
                                    np.asarray(qd, float)).copy()

    def gravity(self, q) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, float)).copy()

    def motor_mass_matrix(self, q) -> np.ndarray:
        """diag(J_a) + T^T M T: the inertia seen by the motor shafts."""
        T = self._T
        return np.diag(self.robot.drives.J_a) + T.T @ self.mass_matrix(q) @ T

    def tip_position(self, q) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return self.data.oMf[self.tool].translation.copy()

    def tip_jacobian(self, q) -> np.ndarray:
        """3x3 translational Jacobian of the tool point, base frame."""
        J = pin.computeFrameJacobian(self.model, self.data, np.asarray(q, float), self.tool,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return J[:3, :].copy()

    def kinetic_energy(self, q, qd) -> float:
        qd = np.asarray(qd, float)
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def potential_energy(self, q) -> float:
        return float(pin.computePotentialEnergy(self.model, self.data, np.asarray(q, float)))
