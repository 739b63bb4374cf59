"""Position-only inverse kinematics of the three gross-motion joints: joint
angles that put the tool point at a desired position, found from the last
solution by damped least squares.

Each iteration: dq = V diag(s / (s^2 + lambda^2)) U^T e with J = U S V^T the
3x3 tool point Jacobian and e the position error. The damping is adaptive
(zero away from singular postures, so the solution is exact there; rising to
``damping_max`` as the smallest singular value falls below ``sigma_min``), so
dq stays bounded near stretched or folded postures where J loses rank; the
step is clamped to ``max_step`` rad per joint and the result to the joint
range. Where the target cannot be reached, the result is the nearest
posture the iterations get to, and :attr:`PositionIK.residual` says by how
much it misses.

>>> ik = PositionIK.for_robot("v15")
>>> q0 = [0.7853, -0.7853, -0.524]
>>> x = ik.arm.tip_position(q0) + [0.0, 0.0, -0.05]
>>> q = ik.solve(x, q0)
>>> bool(np.linalg.norm(ik.arm.tip_position(q) - x) < 1e-9)
True
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from robot_model.parameters import load_robot
from robot_model.pinocchio_model import PinocchioArm
from v15base.errors import UserError

__all__ = ["PositionIK"]


class PositionIK:
    """:param arm: a :class:`robot_model.pinocchio_model.PinocchioArm`.
    :param joint_min, joint_max: joint range (rad).
    :param sigma_min: singular value (m/rad) below which damping sets in.
    :param damping_max: damping at a singular posture (m/rad).
    :param max_step: largest joint change per iteration (rad).
    :param iterations: iterations per solve (warm start: one or two suffice
        for a desired position that moves a few mm per period).
    :param tolerance: position error (m) at which iterating stops.
    """

    def __init__(self, arm, joint_min: Sequence[float], joint_max: Sequence[float], *,
                 sigma_min: float = 0.05, damping_max: float = 0.05, max_step: float = 0.2,
                 iterations: int = 8, tolerance: float = 1e-9) -> None:
        for name, v in (("sigma_min", sigma_min), ("damping_max", damping_max),
                        ("max_step", max_step), ("tolerance", tolerance)):
            if not np.isfinite(v) or v <= 0:
                raise UserError(f"inverse kinematics {name} = {v!r}: must be a number > 0")
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
            raise UserError(f"inverse kinematics iterations = {iterations!r}: an integer >= 1")
        self.arm = arm
        self.lo = np.asarray(joint_min, float)
        self.hi = np.asarray(joint_max, float)
        self.sigma_min = float(sigma_min)
        self.damping_max = float(damping_max)
        self.max_step = float(max_step)
        self.iterations = iterations
        self.tolerance = float(tolerance)
        self.residual = 0.0

    @classmethod
    def for_robot(cls, robot="v15", arm=None, **options) -> "PositionIK":
        r = load_robot(robot) if isinstance(robot, str) else robot
        arm = arm or PinocchioArm(r)
        return cls(arm, r.postures["joint_min"], r.postures["joint_max"], **options)

    def damping(self, s_min: float) -> float:
        """lambda^2 for the smallest singular value s_min."""
        if s_min >= self.sigma_min:
            return 0.0
        r = s_min / self.sigma_min
        return (1.0 - r * r) * self.damping_max * self.damping_max

    def solve(self, x_target: Sequence[float], q_guess: Sequence[float]) -> np.ndarray:
        """Joint angles near q_guess with the tool point at x_target (m, base)."""
        x_target = np.asarray(x_target, float)
        q = np.clip(np.asarray(q_guess, float), self.lo, self.hi)
        arm = self.arm
        e = x_target - arm.tip_position(q)
        for _ in range(self.iterations):
            if float(np.abs(e).max()) <= self.tolerance:
                break
            U, s, Vt = np.linalg.svd(arm.tip_jacobian(q))
            lam2 = self.damping(float(s[-1]))
            dq = Vt.T @ ((s / (s * s + lam2)) * (U.T @ e))
            big = float(np.abs(dq).max())
            if big > self.max_step:
                dq *= self.max_step / big
            q = np.clip(q + dq, self.lo, self.hi)
            e = x_target - arm.tip_position(q)
        self.residual = float(np.linalg.norm(e))
        return q
