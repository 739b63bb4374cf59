"""Software counts -> joint angles (and back), with home offsets, the
transmission's directions and the joint 2 / joint 3 coupling compensated.

The encoders sit on the motor shafts, so the software counts c are motor
angles: motor_angle = 2 pi c / N (N counts per motor revolution). The joint
angles follow through the transmission matrix of robots.toml,
q = motor_to_joint @ motor_angle, so that for an uncoupled joint one count is
|T_jj| 2 pi / N = 5.0e-6 pi rad (io.md) with the joint's own sense, and joint
3's angle also collects 1/100 of joint 2's motor rotation (coupling
compensated by the off-diagonal entry of the same matrix).

Homing fixes, row by row, where each joint is: when joint j is homed,
q_j = q_home_j at the counts read then. With an offset per joint the angles
are q = offset + K @ c, K = motor_to_joint * 2 pi / N.

>>> import math
>>> conv = JointAngles.for_robot("v15")
>>> float(round(conv.count_angle[0] / math.pi, 12))     # rad per count, joint 1
5e-06
>>> conv.set_home(0, q_home=0.5, counts=[0, 0, 0])
>>> round(float(conv.angles([200000, 0, 0])[0]), 9)     # 200000 counts = pi rad
3.641592654
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from controller.calibration import calibration
from robot_model.parameters import load_robot

__all__ = ["JointAngles", "encoder_counts_per_rev"]


def encoder_counts_per_rev(robot) -> int:
    """Quadrature counts per motor revolution of the robot's motor encoders
    (the software's calibration)."""
    return calibration(robot).encoder_counts_per_rev


class JointAngles:
    """Joint angle conversion of one arm (3 joints).

    :param motor_to_joint: q = T @ motor_angle (robots.toml drives.motor_to_joint).
    :param counts_per_rev: encoder counts per motor revolution.
    """

    def __init__(self, motor_to_joint: np.ndarray, counts_per_rev: int) -> None:
        T = np.asarray(motor_to_joint, dtype=float)
        self.K = T * (2.0 * math.pi / counts_per_rev)       # rad of joint per count
        self._K = [[float(x) for x in row] for row in self.K]
        self._Kinv = [[float(x) for x in row] for row in np.linalg.inv(self.K)]
        self.count_angle = np.abs(np.diag(self.K))
        self.offset = [0.0, 0.0, 0.0]
        self.homed = [False, False, False]

    @classmethod
    def for_robot(cls, robot="v15") -> "JointAngles":
        r = load_robot(robot) if isinstance(robot, str) else robot
        return cls(r.drives.motor_to_joint, encoder_counts_per_rev(r))

    def angles(self, counts: Sequence[int]) -> np.ndarray:
        """Joint angles (rad) of the software counts."""
        (k0, k1, k2), (o0, o1, o2) = self._K, self.offset
        c0, c1, c2 = counts
        return np.array([o0 + k0[0] * c0 + k0[1] * c1 + k0[2] * c2,
                         o1 + k1[0] * c0 + k1[1] * c1 + k1[2] * c2,
                         o2 + k2[0] * c0 + k2[1] * c1 + k2[2] * c2])

    def counts(self, q: Sequence[float]) -> np.ndarray:
        """Software counts (float) that would read as joint angles q."""
        Ki, o = self._Kinv, self.offset
        d = [float(q[j]) - o[j] for j in range(3)]
        return np.array([Ki[i][0] * d[0] + Ki[i][1] * d[1] + Ki[i][2] * d[2] for i in range(3)])

    def set_home(self, joint: int, q_home: float, counts: Sequence[int]) -> None:
        """Joint ``joint`` is at angle q_home with the software counts ``counts``."""
        K = self._K[joint]
        self.offset[joint] = float(q_home) - sum(K[m] * float(counts[m]) for m in range(3))
        self.homed[joint] = True

    def count_changed(self, motor: int, old: int, new: int) -> None:
        """A software count was rewritten (zeroed): shift every offset so that
        the joint angles read the same as before."""
        d = float(old) - float(new)
        for j in range(3):
            self.offset[j] += self._K[j][motor] * d

    def set_posture(self, q: Sequence[float], counts: Sequence[int]) -> None:
        """All joints at the known angles q with the counts given (start homed)."""
        for j in range(3):
            self.set_home(j, q[j], counts)

    @property
    def all_homed(self) -> bool:
        return all(self.homed)
