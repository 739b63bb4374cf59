"""Excitation trajectories: single-joint test moves, as the original ran on
the robot (joint 1, then 2, then 3 alone between two postures), each at
several cruise speeds in both directions with holds between the moves.

The speeds spread the friction regressors (sgn w, w, w^2 sgn w) apart; both
directions separate friction (odd in the speed) from gravity (even); joint 3
is swept at two postures of joint 2, and joint 2 through a range around the
vertical, so that the gravity torques of link 3 on joints 2 and 3 change
sign and size (its mass and mass centre). Velocity ramps are cosine blends
(the acceleration is continuous, so derivatives of the measured motion are
smooth).

>>> t, q = excitation_setpoints(EXCITATIONS["joint1"], 0.01)
>>> q.shape[1], bool(abs(q[0] - q[-1]).max() < 1e-9)
(3, True)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller.setpoint_file import write_setpoints
from v15base.errors import UserError

__all__ = ["EXCITATIONS", "Excitation", "excitation_setpoints", "select_excitations",
           "write_excitation"]

RAMP_S = 0.4        # s, cosine velocity blend at each end of a move
HOLD_S = 0.4        # s, held between moves
CRUISE_S = 2.0      # s, longest cruise of a move (slow moves go part of the way)


@dataclass(frozen=True)
class Excitation:
    """One joint moving between ``low`` and ``high`` (rad) while the others
    hold ``posture``; a round trip from ``low`` at each cruise speed (joint
    rad/s), as far as ``high`` or as far as CRUISE_S of cruise takes it."""

    name: str
    joint: int                        # 0-based
    posture: tuple[float, float, float]
    low: float
    high: float
    speeds: tuple[float, ...]
    description: str = ""


EXCITATIONS = {
    "joint1": Excitation("joint1", 0, (0.0, -1.5708, -0.524), -1.2, 1.2,
                         (0.25, 0.7, 1.4, 2.4),
                         "joint 1 alone (the original's first test trajectory), link 2 upright"),
    "joint2": Excitation("joint2", 1, (0.0, -1.5708, -0.524), -2.2, -0.9,
                         (0.15, 0.35, 0.6, 0.9, 1.3),
                         "joint 2 alone through the upright posture (second test trajectory)"),
    "joint3": Excitation("joint3", 2, (0.0, -0.7853, 0.0), -1.6, 1.0,
                         (0.25, 0.7, 1.4, 2.2),
                         "joint 3 alone, link 2 at 45 degrees (third test trajectory)"),
    "joint3-upright": Excitation("joint3-upright", 2, (0.0, -1.5708, 0.0), -1.6, 1.0,
                                 (0.4, 1.2),
                                 "joint 3 alone with link 2 upright: link 3's gravity on "
                                 "joints 2 and 3 at another lever"),
}


def _move(a: float, b: float, v: float, period: float) -> np.ndarray:
    """Positions every ``period`` from a to b (exclusive of a), cruise speed
    v with cosine ramps of RAMP_S: the speed profile integrated exactly."""
    d = abs(b - a)
    ta = RAMP_S
    if d < v * ta:                       # too short to reach v: lower the cruise speed
        v = d / ta
    tc = d / v - ta                      # cruise time (ramps cover v*ta together)
    total = 2 * ta + tc
    n = max(1, int(np.ceil(total / period - 1e-9)))
    t = np.arange(1, n + 1) * period
    t = np.minimum(t, total)
    s = np.where(
        t < ta, v / 2 * (t - ta / np.pi * np.sin(np.pi * t / ta)),
        np.where(t < ta + tc, v * ta / 2 + v * (t - ta),
                 d - v / 2 * ((total - t) - ta / np.pi * np.sin(np.pi * (total - t) / ta))))
    s = np.clip(s, 0.0, d)
    s[-1] = d
    return a + np.sign(b - a) * s


def excitation_setpoints(ex: Excitation, period: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """(t, q) of the excitation: held start, then the round trips."""
    hold = max(1, int(round(HOLD_S / period)))
    path = [np.full(hold, ex.low)]
    for v in ex.speeds:
        top = ex.low + min(ex.high - ex.low, v * (CRUISE_S + RAMP_S))
        path += [_move(ex.low, top, v, period), np.full(hold, top),
                 _move(top, ex.low, v, period), np.full(hold, ex.low)]
    s = np.concatenate(path)
    q = np.tile(np.asarray(ex.posture, float), (s.size, 1))
    q[:, ex.joint] = s
    t = np.arange(s.size) * period
    return t, q


def select_excitations(names=None) -> list[Excitation]:
    """The named excitations (default all), UserError for an unknown name."""
    if not names:
        return list(EXCITATIONS.values())
    out = []
    for n in names:
        if n not in EXCITATIONS:
            raise UserError(f"excitation {n!r}: unknown (known: {', '.join(EXCITATIONS)})")
        out.append(EXCITATIONS[n])
    return out


def write_excitation(ex: Excitation, path, period: float = 0.01) -> Path:
    """The excitation as a setpoint file (docs/setpoint_files.md)."""
    t, q = excitation_setpoints(ex, period)
    write_setpoints(path, t, q, header={
        "robot": "v15", "period_s": period, "created_by": f"v15 identify: excitation {ex.name}",
        "excitation": {"name": ex.name, "joint": ex.joint + 1, "low": ex.low, "high": ex.high,
                       "speeds_rad_s": list(ex.speeds), "description": ex.description}})
    return Path(path)
