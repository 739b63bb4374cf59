"""What every path planner of CPU_1 is: one setpoint per planner period,
parameters settable while it runs, the devices it needs on CPU_0, and the
limits every setpoint must respect (the joint range less the loop's margin,
and the largest step per period the loop can follow: the rule of
controller.follow_limits, the one the setpoint files are checked against).

>>> lim = PlannerLimits("v15", period_ms=10)
>>> lim.check([0.0, 0.0, 0.0], "q")
[0.0, 0.0, 0.0]
>>> lim.check([0.0, 1.0, 0.0], "q")
Traceback (most recent call last):
...
v15base.errors.UserError: q: joint 2 = 1 rad is above its limit 0.440134 rad (the range less the loop's margin)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controller.follow_limits import follow_limits
from robot_model.parameters import load_robot
from runtime.zenoh_layout import as_vector
from v15base.errors import UserError

__all__ = ["Planner", "PlannerLimits", "Setpoint"]


@dataclass
class Setpoint:
    """One planner output: joint angles (rad), speeds (rad/s) or None, and
    what the planner wants recorded with it."""

    q: np.ndarray
    qd: np.ndarray | None = None
    info: dict = field(default_factory=dict)


class PlannerLimits:
    """Joint range (the robot's range less the loop's margin, as CPU_2 checks
    it) and per-period step limit of a robot at a planner period: the rule
    of controller.follow_limits."""

    def __init__(self, robot: str = "v15", period_ms: int = 10,
                 controller_period_ms: int = 10) -> None:
        r = load_robot(robot)
        self.robot = r.name
        lim = follow_limits(r)
        if lim is None:
            self.joint_min = np.asarray(r.postures.get("joint_min", [-np.inf] * 3), float)
            self.joint_max = np.asarray(r.postures.get("joint_max", [np.inf] * 3), float)
        else:
            self.joint_min, self.joint_max = lim.joint_min.copy(), lim.joint_max.copy()
        self.controller_period_ms = int(controller_period_ms)
        self.set_period(period_ms)

    def set_period(self, period_ms: int) -> None:
        """A new planner period (the step limit scales with it, up to the
        controller period: a setpoint is applied within one controller cycle,
        the rule of controller.follow_limits)."""
        self.period_ms = int(period_ms)
        lim = follow_limits(self.robot, min(self.period_ms, self.controller_period_ms) / 1000.0)
        self.step = np.full(3, np.inf) if lim is None else np.asarray(lim.step, float)

    @property
    def speed(self) -> np.ndarray:
        """Largest joint speed (rad/s) the joints can follow."""
        return self.step / (self.period_ms / 1000.0)

    def check(self, q, name: str = "setpoint") -> list[float]:
        """q as a list of three floats inside the joint range, or UserError."""
        v = as_vector(q, 3, name)
        for j in range(3):
            if v[j] < self.joint_min[j]:
                raise UserError(f"{name}: joint {j + 1} = {v[j]:g} rad is below its limit "
                                f"{self.joint_min[j]:g} rad (the range less the loop's margin)")
            if v[j] > self.joint_max[j]:
                raise UserError(f"{name}: joint {j + 1} = {v[j]:g} rad is above its limit "
                                f"{self.joint_max[j]:g} rad (the range less the loop's margin)")
        return v

    def check_step(self, q_from, q_to, what: str = "setpoint") -> None:
        """UserError if going from q_from to q_to in one period is a step
        larger than the joints can follow."""
        d = np.abs(np.asarray(q_to, float) - np.asarray(q_from, float))
        over = np.nonzero(d > self.step * (1 + 1e-9))[0]
        if over.size:
            j = int(over[0])
            raise UserError(f"{what}: joint {j + 1} would step {d[j]:.4g} rad in one period, "
                            f"more than it can follow ({self.step[j]:.4g} rad in "
                            f"{self.period_ms} ms at the loop's speed limit)")

    def clamp_step(self, q_from, q_to, periods: float = 1.0) -> np.ndarray:
        """q_to moved towards q_from until no joint steps beyond its limit in
        ``periods`` planner periods, and into the joint range."""
        a = np.asarray(q_from, float)
        most = self.step * max(1.0, periods)
        d = np.clip(np.asarray(q_to, float) - a, -most, most)
        return np.clip(a + d, self.joint_min, self.joint_max)


class Planner:
    """Base of the path planners (see the module text)."""

    name = "planner"
    devices: tuple[str, ...] = ()    # CPU_0 devices it reads (opened by the switch task)

    def __init__(self, limits: PlannerLimits) -> None:
        self.limits = limits

    def start(self, t_ms: int, q: np.ndarray) -> None:
        """Begin at time ``t_ms`` from the setpoint ``q`` being held."""

    def setpoint(self, t_ms: int) -> Setpoint:
        raise NotImplementedError

    def set(self, params: dict) -> None:
        """Change parameters live (validated first; UserError changes nothing)."""
        if params:
            raise UserError(f"planner {self.name} has no parameters "
                            f"(got {', '.join(sorted(params))})")

    def parameters(self) -> dict:
        return {}

    @property
    def finished(self) -> bool:
        return False
