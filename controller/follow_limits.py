"""The one rule for a trajectory the robot can follow (docs/setpoint_files.md,
"the step rule"): what bounds a setpoint step, wherever a trajectory enters
(the file planner, ``v15 validate``, the planner's writer, the operator
page's file chooser) and in CPU_2, whatever the setpoint's source.

A new setpoint reaches the controller at one of its cycles and is applied in
that cycle, however long the file's own period: the bounds come from the
robot and the controller period ``T`` (the shorter of the controller's and
the setpoint source's period when the source is faster), never from the
file's ``period_s`` alone:

- speed: a joint steps at most ``v_max T``, ``v_max = |T_mj| @ omega_max``
  the motor speed limit through the transmission (``omega_max = v_in_max /
  K_tach`` for the velocity-servo amplifier, ``V_cc / K_m`` - the no-load
  speed at full supply - for a linear amplifier);
- acceleration: two successive steps differ by at most ``a_max T^2``,
  ``a_max = |T_mj| @ (i_max K_m / J_a)`` (the current limit's torque on the
  rotor alone: an upper bound of what any load allows).

>>> lim = follow_limits("v15", 0.01)
>>> [round(float(x), 4) for x in lim.step]
[0.0417, 0.0417, 0.0421]
>>> [round(float(x), 5) for x in lim.step_change]
[0.00605, 0.00605, 0.0065]
>>> lim.first_violation([[0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]]) is None
True
>>> lim.first_violation([[0, 0, 0], [2.9, 0, 0]])[:2]
(1, 0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_model.parameters import Robot, load_robot

__all__ = ["CONTROLLER_PERIOD_S", "FollowLimits", "follow_limits"]

CONTROLLER_PERIOD_S = 0.01      # CPU_2's period unless a run says otherwise
MARGIN = 1e-6                   # relative slack for rounding of written numbers


@dataclass(frozen=True)
class FollowLimits:
    """Per-joint bounds of one setpoint step at controller period ``period_s``."""

    robot: str
    period_s: float
    speed: np.ndarray           # rad/s, joint side
    acceleration: np.ndarray    # rad/s^2, joint side

    @property
    def step(self) -> np.ndarray:
        """Largest change of a joint angle from one setpoint to the next (rad)."""
        return self.speed * self.period_s

    @property
    def step_change(self) -> np.ndarray:
        """Largest difference of two successive steps (rad)."""
        return self.acceleration * self.period_s ** 2

    def first_violation(self, q) -> tuple[int, int, str, float, float] | None:
        """The first row k (>= 1) of q (N, J) that breaks the rule: (k, joint,
        "speed" or "acceleration", the value, the bound); None if it follows."""
        q = np.asarray(q, float)
        if q.ndim != 2 or q.shape[0] < 2:
            return None
        d = np.diff(q, axis=0)
        bad = ~(np.abs(d) <= self.step * (1 + MARGIN) + 1e-12)
        dd = np.diff(d, axis=0)
        bad2 = ~(np.abs(dd) <= self.step_change * (1 + MARGIN) + 1e-9)
        k1 = int(np.argmax(bad.any(axis=1))) if bad.any() else None
        k2 = int(np.argmax(bad2.any(axis=1))) if bad2.any() else None
        if k1 is not None and (k2 is None or k1 <= k2 + 1):
            j = int(np.argmax(bad[k1]))
            return k1 + 1, j, "speed", float(abs(d[k1, j])), float(self.step[j])
        if k2 is not None:
            j = int(np.argmax(bad2[k2]))
            return k2 + 2, j, "acceleration", float(abs(dd[k2, j])), float(self.step_change[j])
        return None

    def describe(self, violation) -> str:
        """A violation of :meth:`first_violation` in words (without the row)."""
        _, j, kind, value, bound = violation
        ms = self.period_s * 1000.0
        if kind == "speed":
            return (f"joint {j + 1} steps {value:.4g} rad, more than it can follow "
                    f"({bound:.4g} rad in one {ms:g} ms controller cycle at the motor speed limit)")
        return (f"joint {j + 1} changes its step by {value:.4g} rad, more than it can follow "
                f"({bound:.4g} rad per {ms:g} ms controller cycle at the current limit)")


def follow_limits(robot, period_s: float = CONTROLLER_PERIOD_S) -> FollowLimits | None:
    """The bounds of ``robot`` (a name of robots.toml or a Robot) at the
    controller period ``period_s``; None for an arm without drives in
    robots.toml (the single-link arm: no bound known)."""
    r = load_robot(robot) if isinstance(robot, str) else robot
    if not isinstance(r, Robot):
        return None
    d = r.drives
    T = np.abs(np.asarray(d.motor_to_joint, float))
    K_m = np.asarray(d.K_m, float)
    if r.amplifier is not None:
        omega = np.full(T.shape[1], r.amplifier.v_in_max / r.amplifier.K_tach)
    else:
        omega = float(d.V_cc) / K_m
    alpha = float(d.i_max) * K_m / np.asarray(d.J_a, float)
    return FollowLimits(r.name, float(period_s), T @ omega, T @ alpha)
