"""The hold planner (the default): keeps the setpoint fixed.

>>> from controller.processes.cpu1.path_planner import PlannerLimits
>>> p = HoldPlanner(PlannerLimits("v15"), [0.7853, -0.7853, -0.524])
>>> p.setpoint(10).q.tolist()
[0.7853, -0.7853, -0.524]
"""

from __future__ import annotations

import threading

import numpy as np

from controller.processes.cpu1.path_planner import Planner, PlannerLimits, Setpoint

__all__ = ["HoldPlanner"]


class HoldPlanner(Planner):
    """Sends the held posture every period; ``set({"q": [...]})`` moves it
    (a step the joints can follow, inside the joint range)."""

    name = "hold"

    def __init__(self, limits: PlannerLimits, q) -> None:
        super().__init__(limits)
        self.q = np.asarray(limits.check(q, "hold posture"), float)
        self._lock = threading.Lock()

    def start(self, t_ms: int, q) -> None:
        with self._lock:
            self.q = np.asarray(self.limits.check(q, "hold posture"), float)

    def follow_controller(self, q) -> None:
        """Hold where the controller holds the arm (its measured angles while
        it is not following the planner), moved into the joint range if it is
        outside: the first setpoint after its re-enable is then a step of
        nothing (controller.control_cycle judges it from the held posture)."""
        v = np.clip(np.asarray(q, float), self.limits.joint_min, self.limits.joint_max)
        with self._lock:
            self.q = v

    def setpoint(self, t_ms: int) -> Setpoint:
        with self._lock:
            return Setpoint(self.q.copy(), np.zeros(3))

    def set(self, params: dict) -> None:
        unknown = set(params) - {"q"}
        if unknown:
            super().set({k: params[k] for k in unknown})
        if "q" in params:
            q = np.asarray(self.limits.check(params["q"], "hold q"), float)
            with self._lock:
                self.limits.check_step(self.q, q, "hold q")
                self.q = q

    def parameters(self) -> dict:
        with self._lock:
            return {"q": self.q.tolist()}
