"""The sinewave planner (the one that proved low-level control first): per
joint a centre, an amplitude, a frequency and a phase, each settable live,

    q_j(t) = centre_j + amplitude_j sin(2 pi frequency_j (t - t_start) + phase_j).

A new parameter set is refused, with the reason, if the wave would leave a
joint's range or ask for more than the loop's speed limit. One that would
jump at the next period by more than the loop can follow (a larger amplitude
mid-wave) is taken, and the setpoints slew to the new wave at the speed
limit (at most one step of the rule per period) until they are on it; the
start of the wave must be a step the loop can follow from the held posture.

>>> from controller.processes.cpu1.path_planner import PlannerLimits
>>> p = SinewavePlanner(PlannerLimits("v15"), {"amplitude": [0.1, 0, 0], "frequency": 0.25})
>>> p.start(0, [0.0, -0.5, 0.0])
>>> p.setpoint(1000).q.round(4).tolist()
[0.1, -0.5, 0.0]
"""

from __future__ import annotations

import math
import threading

import numpy as np

from controller.processes.cpu1.path_planner import Planner, PlannerLimits, Setpoint
from controller.signals import sinewave_at
from runtime.zenoh_layout import as_vector
from v15base.errors import UserError

__all__ = ["SinewavePlanner"]

PARAMS = ("centre", "amplitude", "frequency", "phase")


class SinewavePlanner(Planner):
    name = "sinewave"

    def __init__(self, limits: PlannerLimits, params: dict | None = None) -> None:
        super().__init__(limits)
        self._lock = threading.Lock()
        params = dict(params or {})
        self._given_centre = "centre" in params
        self.p = {"centre": np.zeros(3), "amplitude": np.zeros(3), "frequency": np.zeros(3),
                  "phase": np.zeros(3)}
        self.p = self._merged(params)
        self.t0 = 0
        self._last_t: int | None = None
        self._last_q: np.ndarray | None = None

    def _merged(self, params: dict) -> dict:
        unknown = set(params) - set(PARAMS)
        if unknown:
            raise UserError(f"sinewave: unknown parameter(s) {', '.join(sorted(unknown))} "
                            f"(known: {', '.join(PARAMS)})")
        p = {k: np.asarray(v, float).copy() for k, v in self.p.items()}
        for k, v in params.items():
            p[k] = np.asarray(as_vector(v, 3, f"sinewave {k}"), float)
        c, a, f = p["centre"], p["amplitude"], p["frequency"]
        if np.any(a < 0):
            raise UserError(f"sinewave amplitude {a.tolist()}: must be >= 0 rad")
        if np.any(f < 0):
            raise UserError(f"sinewave frequency {f.tolist()}: must be >= 0 Hz")
        lim = self.limits
        if "centre" in params or self._given_centre:
            lim.check(c - a, "sinewave centre - amplitude")
            lim.check(c + a, "sinewave centre + amplitude")
        speed = a * 2 * math.pi * f
        over = np.nonzero(speed > lim.speed)[0]
        if over.size:
            j = int(over[0])
            raise UserError(f"sinewave joint {j + 1}: peak speed {speed[j]:.3g} rad/s is more than "
                            f"the joint can follow ({lim.speed[j]:.3g} rad/s)")
        return p

    def _wave(self, p: dict, t_ms: int) -> tuple[np.ndarray, np.ndarray]:
        tau = (t_ms - self.t0) / 1000.0
        return sinewave_at(p["centre"], p["amplitude"], p["frequency"], p["phase"], tau)

    def start(self, t_ms: int, q) -> None:
        with self._lock:
            self.t0 = int(t_ms)
            if not self._given_centre:
                c = np.asarray(q, float)
                self.limits.check(c - self.p["amplitude"], "sinewave centre - amplitude")
                self.limits.check(c + self.p["amplitude"], "sinewave centre + amplitude")
                self.p["centre"] = c.copy()
            self.limits.check_step(q, self._wave(self.p, self.t0)[0], "sinewave start")
            self._last_t, self._last_q = None, None

    def setpoint(self, t_ms: int) -> Setpoint:
        with self._lock:
            q, qd = self._wave(self.p, t_ms)
            if self._last_q is not None:            # slewing to a changed wave
                lim = self.limits
                periods = (t_ms - self._last_t) / lim.period_ms
                if (abs(q - self._last_q) > lim.step * max(1.0, periods)).any():
                    q, qd = lim.clamp_step(self._last_q, q, periods), None
            self._last_t, self._last_q = int(t_ms), q
            return Setpoint(q, qd)

    def set(self, params: dict) -> None:
        with self._lock:
            self.p = self._merged(params)
            if "centre" in params:
                self._given_centre = True

    def parameters(self) -> dict:
        with self._lock:
            return {k: v.tolist() for k, v in self.p.items()}
