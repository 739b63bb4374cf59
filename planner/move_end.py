"""The end of a move, one rule for the planner's model and the measurement
(docs/validation.md, "The end of a move").

A move has ended when every joint is within ``position_tol_rad`` of its goal
and below ``speed_tol_rad_s``, and stays there until the energy window ends,
having been there for at least ``dwell_s``. The rule is judged on what a
station sees: the joint angles the controller measured (the encoders) at
each control cycle of the window, the speed being the change between two
consecutive cycles divided by the period. The planner's closed-loop model
and an execution on the emulated robot hand the same signals to
:func:`judge`, so both reach the same verdict for the same motion.

The window is the same for every trajectory of a fixed-time problem: from
the first cycle to the nominal end time plus the settling allowance
``settle_s``, the final setpoint held meanwhile (:func:`window_cycles`; a
free-time problem's window follows each trajectory's own motion time). The tolerances are
the robot's (robots.toml ``[robots.NAME.move_end]``).

>>> from robot_model.parameters import MoveEndRule
>>> rule = MoveEndRule(1e-3, 5e-3, 0.02, 0.05)
>>> q = np.array([[0.0], [0.5e-3], [0.9e-3], [1.0e-3], [1.0e-3], [1.0e-3], [1.0e-3]])
>>> end = judge(rule, q, goal=[1.0e-3], period_s=0.01)
>>> end.ended, round(end.settling_time_s, 3)
(True, 0.04)
>>> judge(rule, q[:3], goal=[1.0e-3], period_s=0.01).reason
'joint 1 is 0.1 mrad from its goal and moving at 0.04 rad/s at the end of the window (0.03 s)'
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from robot_model.parameters import MoveEndRule, ParameterError

__all__ = ["MAX_SETTLE_S", "MoveEnd", "header_allowance", "judge", "rule_of", "settle_cycles",
           "window_cycles"]

MAX_SETTLE_S = 60.0        # the longest settling allowance a robot, problem or file may ask for
FAR_OUTSIDE = 1.0e6        # the excess of a window without cycles or with angles not numbers


def rule_of(robot) -> MoveEndRule:
    """The robot's move-end rule; ParameterError naming the table without one."""
    rule = getattr(robot, "move_end", None)
    if rule is None:
        raise ParameterError(f"robots.{getattr(robot, 'name', robot)}.move_end: missing (the "
                             "closed loop needs the tolerances of the end of a move)")
    return rule


def settle_cycles(settle_s: float, period_s: float, where: str = "settle_s") -> int:
    """The settling allowance in control cycles; ParameterError naming
    ``where`` unless it is a whole number of periods in 0..MAX_SETTLE_S."""
    s, T = float(settle_s), float(period_s)
    if not (math.isfinite(s) and 0.0 <= s <= MAX_SETTLE_S):
        raise ParameterError(f"{where} = {settle_s!r}: expected seconds in 0..{MAX_SETTLE_S:g}")
    n = round(s / T)
    if abs(n * T - s) > 1e-9:
        raise ParameterError(f"{where} = {settle_s:g} s: not a whole number of controller "
                             f"periods ({T:g} s)")
    return int(n)


def window_cycles(move_lines: int, settle_s: float, period_s: float,
                  where: str = "settle_s") -> int:
    """Control cycles in the energy window of a move of ``move_lines``
    setpoint lines (its time span is ``move_lines - 1`` periods) followed by
    ``settle_s`` holding the last line; ParameterError naming ``where`` if
    the window would hold no cycle."""
    n = int(move_lines) - 1 + settle_cycles(settle_s, period_s, where)
    if n < 1:
        raise ParameterError(f"{where}: a move of {move_lines} line(s) with a settling allowance "
                             f"of {settle_s:g} s has no control cycle in its energy window")
    return n


def header_allowance(header: dict, robot, source: str = "setpoint file") -> tuple[float, str]:
    """(seconds, "header") from a setpoint file's ``settle_s`` (what its
    energy estimate counted), or (the robot's allowance, "robot") when the
    header has none; ParameterError naming the file for a bad value."""
    if "settle_s" not in header:
        return float(rule_of(robot).settle_s), "robot"
    v = header["settle_s"]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
            math.isfinite(v) and 0.0 <= v <= MAX_SETTLE_S):
        raise ParameterError(f"{source}: header: settle_s = {v!r}: expected seconds in "
                             f"0..{MAX_SETTLE_S:g}")
    return float(v), "header"


@dataclass(frozen=True)
class MoveEnd:
    """The verdict on one move: whether it ended, when, and how it stood at
    the end of the window."""

    ended: bool
    settling_time_s: float | None     # from the window's start; None if it did not end
    final_error_rad: list[float]      # per joint, measured angle minus goal, last cycle
    final_speed_rad_s: list[float]    # per joint, last cycle
    window_s: float                   # the window's length (cycles times the period)
    position_tol_rad: float
    speed_tol_rad_s: float
    dwell_s: float
    reason: str | None = None
    excess: float = 0.0               # how far outside the band at the end (tolerances as units)

    def as_dict(self) -> dict:
        return asdict(self)


def judge(rule: MoveEndRule, q, goal, period_s: float) -> MoveEnd:
    """The verdict for the joint angles ``q`` (one row per control cycle of
    the window, as the controller measured them) against ``goal``."""
    q = np.asarray(q, float)
    if q.ndim == 1:
        q = q.reshape(-1, 1)
    goal = np.asarray(goal, float).reshape(-1)
    n, nj = q.shape
    window = n * float(period_s)
    if n == 0:
        return MoveEnd(False, None, [], [], 0.0, rule.position_tol_rad, rule.speed_tol_rad_s,
                       rule.dwell_s, "the window holds no control cycle", FAR_OUTSIDE)
    err = q - goal
    speed = np.zeros_like(q)
    speed[1:] = np.diff(q, axis=0) / float(period_s)
    inside = np.all((np.abs(err) <= rule.position_tol_rad)
                    & (np.abs(speed) <= rule.speed_tol_rad_s), axis=1)
    # the first cycle from which the arm stays in the band to the window's end
    outside = np.nonzero(~inside)[0]
    first = 0 if not len(outside) else int(outside[-1]) + 1
    in_band_s = (n - first) * float(period_s)
    fe = [float(x) for x in err[-1]]
    fs = [float(x) for x in speed[-1]]
    common = dict(final_error_rad=fe, final_speed_rad_s=fs, window_s=window,
                  position_tol_rad=rule.position_tol_rad, speed_tol_rad_s=rule.speed_tol_rad_s,
                  dwell_s=rule.dwell_s)
    if first < n and in_band_s >= rule.dwell_s - 1e-9:
        return MoveEnd(True, first * float(period_s), **common)
    if not np.all(np.isfinite(q[-2:])):
        j = int(np.argmax(~np.all(np.isfinite(q[-2:]), axis=0)))
        return MoveEnd(False, None, **common, excess=FAR_OUTSIDE,
                       reason=f"joint {j + 1}'s angle is not a number at the end of the window "
                              f"({window:.2f} s)")
    ratio = np.maximum(np.abs(err[-1]) / rule.position_tol_rad,
                       np.abs(speed[-1]) / rule.speed_tol_rad_s)
    j = int(np.argmax(ratio))
    if first < n:
        # in the band at the end, but not for the dwell
        reason = (f"the arm entered the band {in_band_s:.2f} s before the end of the window "
                  f"({window:.2f} s), less than the dwell of {rule.dwell_s:g} s")
        excess = 1.0 - in_band_s / rule.dwell_s if rule.dwell_s > 0 else 0.0
    else:
        reason = (f"joint {j + 1} is {1000.0 * abs(err[-1, j]):.1f} mrad from its goal and moving "
                  f"at {abs(speed[-1, j]):.2g} rad/s at the end of the window ({window:.2f} s)")
        excess = float(ratio[j])
    return MoveEnd(False, None, **common, reason=reason, excess=float(excess))
