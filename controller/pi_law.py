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

Anti-windup: conditional integration. The integral of a joint is not advanced
in a cycle where its servo driver output is clipped and the error would drive
it further into the clip; it resumes as soon as the output leaves the limit or
the error changes sign. The integral therefore never grows while the drive is
saturated, and a setpoint step larger than the clip range does not overshoot
by an accumulated integral.

>>> law = PiLaw.for_robot("v15")
>>> law.update([0.01, 0.0, 0.0], [0.0, 0.0, 0.0]).tolist()
[51, 0, 0]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from v15hil.errors import UserError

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

    def validated(self) -> "PiGains":
        kp = np.asarray(self.K_P, dtype=float).reshape(-1)
        ki = np.asarray(self.K_I, dtype=float).reshape(-1)
        for name, v, (lo, hi) in (("K_P", kp, self.K_P_RANGE), ("K_I", ki, self.K_I_RANGE)):
            if v.shape != (3,):
                raise UserError(f"{name}: expected 3 values, got {v.size}")
            if not np.all(np.isfinite(v)) or np.any(v < lo) or np.any(v > hi):
                raise UserError(f"{name} = {v.tolist()} is outside [{lo}, {hi}]")
        lo, hi = self.PERIOD_RANGE
        if not (lo <= float(self.period) <= hi):
            raise UserError(f"period = {self.period} s is outside [{lo}, {hi}]")
        lo, hi = self.LIMIT_RANGE
        if not (lo <= int(self.limit) <= hi) or int(self.limit) != self.limit:
            raise UserError(f"limit = {self.limit} is not an integer in [{lo}, {hi}]")
        if self.integral not in ("sum", "time"):
            raise UserError(f"integral = {self.integral!r} is not 'sum' or 'time'")
        return PiGains(kp, ki, float(self.period), int(self.limit), self.integral)


class PiLaw:
    """The PI law with its integral state (one instance per controller)."""

    name = "pi"

    def __init__(self, direction: np.ndarray, gains: PiGains | None = None) -> None:
        self.direction = np.asarray(direction, dtype=float)
        self.gains = (gains or PiGains()).validated()
        self.integral = np.zeros(3)
        self.last_output = np.zeros(3, dtype=np.int64)

    @classmethod
    def for_robot(cls, robot="v15", gains: PiGains | None = None) -> "PiLaw":
        from plant_fmu.parameters import load_robot

        r = load_robot(robot) if isinstance(robot, str) else robot
        return cls(servo_direction_matrix(r.drives.motor_to_joint), gains)

    def set_gains(self, gains: PiGains) -> None:
        """New gains and period; validated first, effective at the next update."""
        self.gains = gains.validated()

    def reset(self) -> None:
        self.integral[:] = 0.0
        self.last_output[:] = 0

    def update(self, setpoint: Sequence[float], measured: Sequence[float]) -> np.ndarray:
        """One control cycle: servo driver counts (int64, clipped)."""
        g = self.gains
        e = np.asarray(setpoint, dtype=float) - np.asarray(measured, dtype=float)
        step = e if g.integral == "sum" else e * g.period
        trial = self.integral + step
        u = g.K_P * e + g.K_I * trial
        raw = self.direction @ u
        counts = np.rint(raw)
        clipped = np.clip(counts, -g.limit, g.limit)
        # conditional integration: hold the integral of joints whose drive is
        # clipped in the direction the error pushes
        pushing = np.abs(self.direction.T) @ (np.abs(counts) > g.limit)
        grows = np.sign(self.direction.T @ np.sign(counts)) == np.sign(e)
        hold = (pushing > 0) & grows & (e != 0)
        self.integral = np.where(hold, self.integral, trial)
        if np.any(hold):
            u = g.K_P * e + g.K_I * self.integral
            clipped = np.clip(np.rint(self.direction @ u), -g.limit, g.limit)
        self.last_output = clipped.astype(np.int64)
        return self.last_output.copy()
