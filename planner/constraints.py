"""The one set of constraints of a problem: what every method optimises
under and what the evaluator, the setpoint writer and ``v15 validate``
check (docs/planner.md, "Constraints").

- the limited quantity (motor torque or armature current) and its limit, and
  the supply voltage: a drive's armature voltage ``R_a i + K_m omega`` plus
  its amplifier's own drop ``R_Tr |i|`` within the supply ``V_cc``
  (:func:`planner.drive_model.voltage_headroom`), both judged by the energy
  model on its samples (the closed-loop model simulates the amplifier
  itself);
- the joint range: ``[limits].joint_range`` when the problem asks for it,
  and always the step rule's range (the robot's less the margin the loop
  needs, :mod:`controller.follow_limits`), the tighter of the two;
- the joint speed: ``[limits].joint_speed`` when given, and the step rule's
  speed, the tighter of the two; the joint acceleration: the step rule's;
- the step rule itself on the setpoints the trajectory is written as (the
  setpoint writer's and CPU_2's check, to the digit);
- the move-end condition, judged by the closed-loop model
  (:mod:`planner.move_end`).

A method reads its bounds here (the collocation NLP holds them at every
quadrature point, less its margin); :meth:`Constraints.problems` is the
evaluator's check of a trajectory, each reason naming the joint, the time
or setpoint row and the value that broke the bound.

>>> from planner.problem import load_problem
>>> c = constraints_of(load_problem("three-link"))
>>> [round(float(v), 3) for v in c.speed]          # the no-load speed at 24 V
[0.6, 0.6, 0.6]
>>> c.supply_V
24.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.follow_limits import CONTROLLER_PERIOD_S, FollowLimits, follow_limits

__all__ = ["Constraints", "constraints_of"]

SAMPLES = 201       # samples of a trajectory for the range and speed checks


@dataclass(frozen=True)
class Constraints:
    """The bounds of one problem (None: not bounded)."""

    quantity: str
    limit: float
    joint_min: np.ndarray | None
    joint_max: np.ndarray | None
    speed: np.ndarray | None            # rad/s, joint side
    acceleration: np.ndarray | None     # rad/s^2, joint side
    supply_V: float | None              # V_cc: the voltage constraint's bound (drive_model)
    rule: FollowLimits | None           # the step rule on the written setpoints
    period: float                       # s, of the written setpoints
    own_range: tuple | None = None      # [limits].joint_range, [limits].joint_speed:
    own_speed: np.ndarray | None = None  # the problem's own, checked on samples

    def problems(self, trajectory) -> list[str]:
        """What of the range, speed and step rule the trajectory breaks (the
        first violation of each kind, in words); empty when it holds them:
        the problem's own [limits] on samples of the trajectory, then the
        step rule (its speed, acceleration and range) on the setpoints it is
        written as. The limited quantity, the voltage and the move end are
        the energy model's to judge (they need its dynamics)."""
        out = []
        T = float(trajectory.duration)
        s = trajectory.sample(np.linspace(0.0, T, SAMPLES))
        if self.own_speed is not None:
            over = np.abs(s.qd) - self.own_speed
            if np.any(over > 1e-9):
                k, j = np.unravel_index(int(np.argmax(over)), over.shape)
                out.append(f"joint {j + 1} exceeds its speed limit {self.own_speed[j]:.4g} "
                           f"rad/s (reaches {abs(s.qd[k, j]):.4g} at t = {s.t[k]:.4g} s)")
        if self.own_range is not None:
            lo, hi = self.own_range
            worst = np.maximum(lo - s.q, s.q - hi)
            if np.any(worst > 1e-9):
                k, j = np.unravel_index(int(np.argmax(worst)), worst.shape)
                out.append(f"joint {j + 1} leaves its range [{lo[j]:.6g}, {hi[j]:.6g}] rad "
                           f"(reaches {s.q[k, j]:.6g} at t = {s.t[k]:.4g} s)")
        if not out and self.rule is not None:
            bad = self.rule.first_violation(trajectory.setpoints(self.period).q)
            if bad is not None:
                out.append(f"its setpoints break the step rule at row {bad[0] + 1}: "
                           f"{self.rule.describe(bad)}")
        return out


def constraints_of(problem) -> Constraints:
    """The constraints of a :class:`~planner.problem.Problem`: its limits
    (robots.toml and the problem file's [limits]), the supply of the robot
    its model is built on, and the step rule of the robot its setpoint files
    name and whose controller executes them (``problem.robot_name``: the
    rule the writer and CPU_2 check, also when the model is another robot's,
    an identified robot file or a truth of ``v15 validate``) at its setpoint
    period."""
    robot = problem.robot
    period = float(problem.energy.period)
    rule = follow_limits(problem.robot_name, min(period, CONTROLLER_PERIOD_S))
    lo = hi = own_range = None
    if problem.joint_range is not None:
        lo, hi = (np.asarray(v, float) for v in problem.joint_range)
        own_range = (lo, hi)
    if rule is not None:
        lo = rule.joint_min if lo is None else np.maximum(lo, rule.joint_min)
        hi = rule.joint_max if hi is None else np.minimum(hi, rule.joint_max)
    own_speed = speed = (None if problem.joint_speed is None
                         else np.asarray(problem.joint_speed, float))
    if rule is not None:
        speed = rule.speed if speed is None else np.minimum(speed, rule.speed)
    drives = getattr(robot, "drives", None)
    supply = None if drives is None else float(drives.V_cc)
    return Constraints(problem.quantity, float(problem.limit), lo, hi, speed,
                       None if rule is None else rule.acceleration, supply, rule, period,
                       own_range, own_speed)
