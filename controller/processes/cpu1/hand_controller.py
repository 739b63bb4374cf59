"""The hand controller planner: reads the six-axis hand controller's data
(published by CPU_0's hand controller server), makes Cartesian setpoints of
the tool point and converts them to joint angles with the arm's inverse
kinematics.

Each period: the translational axes (x, y, z, each -1..1 after the server's
scaling, with a dead band) command a tool point velocity ``gain_m_s`` times
the deflection; the Cartesian setpoint moves by that velocity times the
period; the arm's position inverse kinematics (controller/impedance's
PositionIK: damped least squares, position only, three joints, robust near
singular postures; ``damping`` is its damping at a singular posture) finds
joint angles for it from the last joint setpoint.
The joint step is clamped to what the joints can follow and to the joint
range; where the arm cannot reach the Cartesian setpoint, the setpoint is
pulled back to where the arm is, so it never winds up. The rotational axes
are not used (the three gross-motion joints only position the tool point).

>>> from controller.processes.cpu1.path_planner import PlannerLimits
>>> axes = [0.0] * 6
>>> p = HandControllerPlanner(PlannerLimits("v15"), lambda: axes)
>>> p.start(0, [0.7853, -0.7853, -0.524])
>>> x0 = p.x.copy(); axes[2] = 1.0
>>> for k in range(1, 11):
...     sp = p.setpoint(10 * k)
>>> round(float(p.arm.tip_position(sp.q)[2] - x0[2]), 3)   # 10 periods at 0.1 m/s up
0.01
"""

from __future__ import annotations

import threading
from typing import Callable, Sequence

import numpy as np

from controller.processes.cpu1.path_planner import Planner, PlannerLimits, Setpoint
from v15base.errors import UserError

__all__ = ["HandControllerPlanner", "warm_up"]


def warm_up() -> None:
    """Import the hand planner's kinematics now: a real-time cpu1 does it before
    the start, so that a switch to the hand planner does not import pinocchio
    while the planner task runs."""
    import controller.impedance.inverse_kinematics  # noqa: F401 - imported for its cost now
    import robot_model.pinocchio_model  # noqa: F401 - imported for its cost now


class HandControllerPlanner(Planner):
    """Cartesian rate control from the hand controller (see the module text).

    :param source: () -> the latest six axes (-1..1) or None (no data yet:
        no motion).
    """

    name = "hand"
    devices = ("hand",)
    PARAMS = ("gain_m_s", "deadband", "damping")

    def __init__(self, limits: PlannerLimits, source: Callable[[], Sequence[float] | None],
                 params: dict | None = None, arm=None) -> None:
        super().__init__(limits)
        # deferred: start-up cost (pinocchio and the IK for a planner cpu1 may never build)
        from controller.impedance.inverse_kinematics import PositionIK
        from robot_model.pinocchio_model import PinocchioArm

        if arm is None:
            arm = PinocchioArm(limits.robot)
        self.arm = arm
        self.source = source
        self.gain_m_s = 0.1
        self.deadband = 0.05
        self.damping = 0.01
        self.ik = PositionIK(arm, limits.joint_min, limits.joint_max, damping_max=self.damping,
                             iterations=4)
        self._lock = threading.Lock()
        self.set(params or {})
        self.q = None
        self.x = None

    def set(self, params: dict) -> None:
        unknown = set(params) - set(self.PARAMS)
        if unknown:
            raise UserError(f"hand planner: unknown parameter(s) {', '.join(sorted(unknown))} "
                            f"(known: {', '.join(self.PARAMS)})")
        new = {k: params.get(k, getattr(self, k)) for k in self.PARAMS}
        for k, v in new.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise UserError(f"hand planner {k} = {v!r}: must be a number >= 0")
        if new["deadband"] >= 1:
            raise UserError(f"hand planner deadband {new['deadband']}: must be below 1")
        if new["damping"] <= 0:
            raise UserError(f"hand planner damping {new['damping']}: must be above 0")
        with self._lock:
            for k, v in new.items():
                setattr(self, k, float(v))
            self.ik.damping_max = self.damping

    def parameters(self) -> dict:
        return {k: getattr(self, k) for k in self.PARAMS}

    def start(self, t_ms: int, q) -> None:
        with self._lock:
            self.q = np.asarray(self.limits.check(q, "hand planner start"), float)
            self.x = self.arm.tip_position(self.q)

    def _deflection(self) -> np.ndarray:
        axes = self.source()
        if axes is None:
            return np.zeros(3)
        u = np.clip(np.asarray(axes[:3], float), -1.0, 1.0)
        u[np.abs(u) < self.deadband] = 0.0
        return u

    def setpoint(self, t_ms: int) -> Setpoint:
        with self._lock:
            dt = self.limits.period_ms / 1000.0
            u = self._deflection()
            if np.any(u):
                self.x = self.x + self.gain_m_s * dt * u
                q_ik = self.ik.solve(self.x, self.q)
                q_new = self.limits.clamp_step(self.q, q_ik)
                if np.linalg.norm(self.arm.tip_position(q_new) - self.x) > 1e-4:
                    self.x = self.arm.tip_position(q_new)   # unreachable: no wind-up
            else:
                q_new = self.q
            qd = (q_new - self.q) / dt
            self.q = q_new
            return Setpoint(q_new.copy(), qd, {"x": self.x.copy(), "deflection": u})
