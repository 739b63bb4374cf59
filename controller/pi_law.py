"""PI joint position control of CPU_2: the one piece of code used by the 100 Hz
controller process and by the planner's closed-loop energy model.

Per joint: error e = setpoint - measured angle (rad); u = K_P e + K_I * I with
I the integral of the error; the joint commands u are mapped to the servo
drivers through the transmission's directions and coupling (see
:func:`servo_direction_matrix`), rounded to integers and clipped to +-limit.

The integral is ambiguous in the source ("K_I times the integral of error"
with K_I = 100): ``integral="sum"`` (default) accumulates e once per cycle, as a
fixed-point controller of the period does, so K_I is per cycle;
``integral="time"`` accumulates e * period (K_I per second).

Anti-windup: conditional integration. The integral of joint j is not advanced
in a cycle where a servo driver output that joint j feeds is clipped and the
error of joint j pushes that output further into the clip; it resumes as soon
as the output leaves the limit or the error changes sign. The integral
therefore never grows while the drive is saturated, and a setpoint step larger
than the clip range does not overshoot by an accumulated integral.

Bumpless start: :meth:`PiLaw.reset` with a :class:`~controller.law.HoldState`
presets the integral so that the first output at zero error equals the servo
counts being output (a controller switch or a re-enable does not jump).

>>> law = PiLaw.for_robot("v15")
>>> law.update([0.01, 0.0, 0.0], [0.0, 0.0, 0.0]).tolist()
[51, 0, 0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from robot_model.parameters import load_robot
from v15base.errors import UserError

__all__ = ["PiGains", "PiLaw", "servo_direction_matrix"]


def servo_direction_matrix(motor_to_joint: np.ndarray) -> np.ndarray:
    """Joint commands -> servo driver commands: the inverse transmission scaled
    so that an uncoupled joint maps with magnitude 1 and the motor's sense.

    For the V15 (joint 2 opposite sense, joint 3 coupled to joint 2):

    >>> import numpy as np
    >>> T = np.array([[0.01, 0, 0], [0, -0.01, 0], [0, -0.0001, -0.01]])
    >>> (servo_direction_matrix(T).round(4) + 0.0).tolist()
    [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.01, -1.0]]
    """
    T = np.asarray(motor_to_joint, dtype=float)
    Tinv = np.linalg.inv(T)
    scale = np.abs(np.diag(T))
    return Tinv * scale[np.newaxis, :]


@dataclass
class PiGains:
    """Gains per joint, the controller period and the output clip."""

    K_P: np.ndarray = field(default_factory=lambda: np.full(3, 5000.0))
    K_I: np.ndarray = field(default_factory=lambda: np.full(3, 100.0))
    period: float = 0.010
    limit: int = 1000
    integral: str = "sum"

    # bounds of what the operator may set (validated before anything changes)
    K_P_RANGE = (0.0, 50000.0)
    K_I_RANGE = (0.0, 10000.0)
    PERIOD_RANGE = (0.001, 0.1)
    LIMIT_RANGE = (0, 2047)

    def as_dict(self) -> dict:
        """Plain values (for JSON and the recording)."""
        return {"K_P": np.asarray(self.K_P, float).tolist(),
                "K_I": np.asarray(self.K_I, float).tolist(),
                "limit": int(self.limit), "period": float(self.period), "integral": self.integral}

    def validated(self) -> "PiGains":
        """A checked copy (K_P, K_I as float arrays of 3); raises UserError."""
        kp = np.asarray(self.K_P, dtype=float).reshape(-1)
        ki = np.asarray(self.K_I, dtype=float).reshape(-1)
        if kp.size == 1:
            kp = np.full(3, float(kp[0]))
        if ki.size == 1:
            ki = np.full(3, float(ki[0]))
        for name, v, (lo, hi) in (("K_P", kp, self.K_P_RANGE), ("K_I", ki, self.K_I_RANGE)):
            if v.shape != (3,):
                raise UserError(f"{name}: expected 3 values, got {v.size}")
            if not np.all(np.isfinite(v)) or np.any(v < lo) or np.any(v > hi):
                raise UserError(f"{name} = {v.tolist()} is outside [{lo}, {hi}]")
        lo, hi = self.PERIOD_RANGE
        try:
            period = float(self.period)
        except (TypeError, ValueError):
            raise UserError(f"period = {self.period!r} is not a number") from None
        if not (lo <= period <= hi):
            raise UserError(f"period = {self.period} s is outside [{lo}, {hi}]")
        lo, hi = self.LIMIT_RANGE
        if isinstance(self.limit, bool) or not (lo <= self.limit <= hi) or int(self.limit) != self.limit:
            raise UserError(f"limit = {self.limit} is not an integer in [{lo}, {hi}]")
        if self.integral not in ("sum", "time"):
            raise UserError(f"integral = {self.integral!r} is not 'sum' or 'time'")
        return PiGains(kp, ki, period, int(self.limit), self.integral)


class PiLaw:
    """The PI law with its integral state (one instance per controller).

    Implements :class:`controller.law.ControllerLaw`. The arithmetic runs on
    plain floats (three joints): a numpy call per element costs more than the
    element's arithmetic, and the 100 Hz process and the planner's many
    closed-loop runs both sit in this loop.
    """

    name = "pi"

    def __init__(self, direction: np.ndarray, gains: PiGains | None = None) -> None:
        d = np.asarray(direction, dtype=float)
        if d.shape != (3, 3):
            raise UserError(f"direction matrix: expected shape (3, 3), got {d.shape}")
        self.direction = d
        self._d = [[float(x) for x in row] for row in d]
        self._dinv = [[float(x) for x in row] for row in np.linalg.inv(d)]
        self._set(gains or PiGains())
        self._integral = [0.0, 0.0, 0.0]
        self.last_output = np.zeros(3, dtype=np.int64)

    @classmethod
    def for_robot(cls, robot="v15", gains: PiGains | None = None) -> "PiLaw":
        r = load_robot(robot) if isinstance(robot, str) else robot
        return cls(servo_direction_matrix(r.drives.motor_to_joint), gains)

    def _set(self, gains: PiGains) -> None:
        g = gains.validated()
        self.gains = g
        self._kp = [float(x) for x in g.K_P]
        self._ki = [float(x) for x in g.K_I]
        self._dt = 1.0 if g.integral == "sum" else g.period
        self._limit = g.limit

    # ---- ControllerLaw ----

    @property
    def parameters(self) -> PiGains:
        return self.gains

    @property
    def period(self) -> float:
        return self.gains.period

    def validate(self, gains: PiGains) -> PiGains:
        """Check new gains without applying them (raises UserError)."""
        if not isinstance(gains, PiGains):
            raise UserError(f"PI law parameters must be PiGains, got {type(gains).__name__}")
        return gains.validated()

    def set_parameters(self, gains: PiGains) -> None:
        """New gains and period; validated first, effective at the next update."""
        self._set(self.validate(gains))

    set_gains = set_parameters

    @property
    def integral(self) -> np.ndarray:
        return np.array(self._integral)

    def reset(self, state=None) -> None:
        """Clear the integral; with a HoldState, preset it for a bumpless start
        (output at zero error = ``state.servo_counts``)."""
        self._integral = [0.0, 0.0, 0.0]
        self.last_output = np.zeros(3, dtype=np.int64)
        if state is None or state.servo_counts is None:
            return
        u_out = [float(x) for x in state.servo_counts]
        # joint commands that give those servo counts: u = D^-1 counts
        u = [sum(self._dinv[j][i] * u_out[i] for i in range(3)) for j in range(3)]
        self._integral = [u[j] / self._ki[j] if self._ki[j] > 0 else 0.0 for j in range(3)]
        self.last_output = np.asarray(state.servo_counts, dtype=np.int64).copy()

    def update(self, setpoint: Sequence[float], measured: Sequence[float]) -> np.ndarray:
        """One control cycle: servo driver counts (int64, clipped; a new array
        each call)."""
        kp, ki, d, lim, dt = self._kp, self._ki, self._d, self._limit, self._dt
        sp = setpoint.tolist() if isinstance(setpoint, np.ndarray) else setpoint
        qm = measured.tolist() if isinstance(measured, np.ndarray) else measured
        e0, e1, e2 = (float(sp[0]) - float(qm[0]), float(sp[1]) - float(qm[1]),
                      float(sp[2]) - float(qm[2]))
        i0, i1, i2 = self._integral
        t0, t1, t2 = i0 + e0 * dt, i1 + e1 * dt, i2 + e2 * dt
        u0, u1, u2 = kp[0] * e0 + ki[0] * t0, kp[1] * e1 + ki[1] * t1, kp[2] * e2 + ki[2] * t2
        d0, d1, d2 = d
        counts = [float(round(d0[0] * u0 + d0[1] * u1 + d0[2] * u2)),
                  float(round(d1[0] * u0 + d1[1] * u1 + d1[2] * u2)),
                  float(round(d2[0] * u0 + d2[1] * u1 + d2[2] * u2))]
        integral = [t0, t1, t2]
        if abs(counts[0]) > lim or abs(counts[1]) > lim or abs(counts[2]) > lim:
            # hold the integral of a joint whose error pushes a clipped output
            # further into its clip (through that output's direction entry)
            e = (e0, e1, e2)
            clipped = [abs(c) > lim for c in counts]
            hold = [
                e[j] != 0.0 and any(
                    clipped[i] and d[i][j] * math.copysign(1.0, counts[i]) * e[j] > 0.0
                    for i in range(3))
                for j in range(3)
            ]
            if any(hold):
                integral = [self._integral[j] if hold[j] else integral[j] for j in range(3)]
                u = [kp[j] * e[j] + ki[j] * integral[j] for j in range(3)]
                raw = [d[i][0] * u[0] + d[i][1] * u[1] + d[i][2] * u[2] for i in range(3)]
                counts = [float(round(r)) for r in raw]
        self._integral = integral
        out = np.array([min(max(c, -lim), lim) for c in counts], dtype=np.int64)
        self.last_output = out
        return out
