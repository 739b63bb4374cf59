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

One more run is never fitted: ``three-joints`` (:class:`JointSweep`), all
three joints moving at once between two postures at two speeds, a motion
unlike any the fit saw (coupled inertia, Coriolis terms, link 3's gravity at
postures between the single-joint ones). The identified model predicts its
currents; how far it misses, against the A/D's noise, says whether the fit
holds (:mod:`planner.identify.holdout`).

>>> t, q = excitation_setpoints(EXCITATIONS["joint1"], 0.01)
>>> q.shape[1], bool(abs(q[0] - q[-1]).max() < 1e-9)
(3, True)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from v15base.errors import UserError

__all__ = ["ADC_NOISE_V", "EXCITATIONS", "HELD_OUT", "Excitation", "JointSweep", "excitation_setpoints",
           "select_excitations", "write_excitation"]

RAMP_S = 0.4        # s, cosine velocity blend at each end of a move
HOLD_S = 0.4        # s, held between moves
CRUISE_S = 2.0      # s, longest cruise of a move (slow moves go part of the way)
ADC_NOISE_V = 0.003  # V, Gaussian noise of every RTI-600 conversion during excitation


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
    held_out = False

    def setpoints(self, period: float) -> np.ndarray:
        """(n, 3) joint setpoints every ``period``: held start, the round trips."""
        hold = max(1, int(round(HOLD_S / period)))
        path = [np.full(hold, self.low)]
        for v in self.speeds:
            top = self.low + min(self.high - self.low, v * (CRUISE_S + RAMP_S))
            path += [_move(self.low, top, v, period), np.full(hold, top),
                     _move(top, self.low, v, period), np.full(hold, self.low)]
        s = np.concatenate(path)
        q = np.tile(np.asarray(self.posture, float), (s.size, 1))
        q[:, self.joint] = s
        return q

    def header(self) -> dict:
        return {"name": self.name, "joint": self.joint + 1, "low": self.low, "high": self.high,
                "speeds_rad_s": list(self.speeds), "description": self.description}


@dataclass(frozen=True)
class JointSweep:
    """Every joint at once from posture ``a`` to ``b`` and back, each at its
    cruise speed ``speeds`` (joint rad/s) times each factor of ``scales``,
    all starting together; the joints that arrive first hold until the last
    one does."""

    name: str
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    speeds: tuple[float, float, float]
    scales: tuple[float, ...]
    description: str = ""
    held_out: bool = False

    def setpoints(self, period: float) -> np.ndarray:
        hold = max(1, int(round(HOLD_S / period)))
        a, b = np.asarray(self.a, float), np.asarray(self.b, float)
        if np.allclose(a, b):
            return np.tile(a, (hold, 1))
        path = [np.tile(a, (hold, 1))]
        for f in self.scales:
            for x, y in ((a, b), (b, a)):
                moves = [_move(x[j], y[j], self.speeds[j] * f, period) if x[j] != y[j]
                         else np.full(1, x[j]) for j in range(3)]
                n = max(len(m) for m in moves)
                path.append(np.column_stack([np.concatenate([m, np.full(n - len(m), m[-1])])
                                             for m in moves]))
                path.append(np.tile(y, (hold, 1)))
        return np.vstack(path)

    def header(self) -> dict:
        return {"name": self.name, "joints": [1, 2, 3], "from": list(self.a), "to": list(self.b),
                "speeds_rad_s": list(self.speeds), "scales": list(self.scales),
                "held_out": self.held_out, "description": self.description}


EXCITATIONS = {
    "joint1": Excitation("joint1", 0, (0.0, -1.5708, -0.524), -1.2, 1.2,
                         (0.25, 0.7, 1.4, 1.8),
                         "joint 1 alone (the original's first test trajectory), link 2 upright"),
    "joint2": Excitation("joint2", 1, (0.0, -1.5708, -0.524), -2.1, -0.9,
                         (0.15, 0.35, 0.6, 0.9, 1.05),
                         "joint 2 alone through the upright posture (second test trajectory)"),
    "joint3": Excitation("joint3", 2, (0.0, -0.7853, 0.0), -1.6, 1.0,
                         (0.25, 0.7, 1.4, 1.8),
                         "joint 3 alone, link 2 at 45 degrees (third test trajectory)"),
    "joint3-upright": Excitation("joint3-upright", 2, (0.0, -1.5708, 0.0), -1.6, 1.0,
                                 (0.4, 1.2),
                                 "joint 3 alone with link 2 upright: link 3's gravity on "
                                 "joints 2 and 3 at another lever"),
    # joint 1 at three more postures of joints 2 and 3: the inertia about the
    # vertical axis depends on them (link 2's and 3's inertias and products)
    "joint1-reach": Excitation("joint1-reach", 0, (0.0, -0.785, 0.0), -1.2, 1.2,
                               (0.25, 0.7, 1.4), "joint 1 alone, the arm reaching out"),
    "joint1-folded": Excitation("joint1-folded", 0, (0.0, -1.9, 1.2), -1.2, 1.2,
                                (0.25, 0.7, 1.4), "joint 1 alone, link 3 folded back"),
    "joint1-low": Excitation("joint1-low", 0, (0.0, -2.1, -1.4), -1.2, 1.2,
                             (0.25, 0.7, 1.4), "joint 1 alone, link 2 back, link 3 down"),
    # joints 2 and 3 together (both motors sliding: the rotor inertia of
    # motor 3 apart from link 3's inertia about its axis), same and opposite senses
    "joints23": JointSweep("joints23", (0.0, -2.1, -1.5), (0.0, -0.9, 0.9), (0.0, 0.6, 1.2),
                           (0.5, 1.0, 1.5), "joints 2 and 3 together, the same sense"),
    "joints23-counter": JointSweep("joints23-counter", (0.0, -2.1, 0.9), (0.0, -0.9, -1.5),
                                   (0.0, 0.6, 1.2), (0.5, 1.0, 1.5),
                                   "joints 2 and 3 together, opposite senses"),
    # all three at once (the couplings between joint 1 and joints 2, 3)
    "sweep-a": JointSweep("sweep-a", (-1.0, -1.1, -1.4), (1.0, -2.0, 0.6), (1.2, 0.5, 1.0),
                          (0.6, 1.0), "every joint at once, first pair of postures"),
    "sweep-b": JointSweep("sweep-b", (1.0, -0.6, 0.2), (-1.0, -1.6, -1.2), (1.4, 0.5, 0.8),
                          (0.6, 1.0), "every joint at once, second pair of postures"),
}
# never fitted: the identified model predicts it (planner/identify/holdout.py)
HELD_OUT = {
    "three-joints": JointSweep("three-joints", (-0.9, -1.95, -1.3), (0.9, -1.05, 0.5),
                               (1.0, 0.5, 1.1), (0.6, 1.0),
                               "every joint at once between two postures, held out of the fit",
                               held_out=True),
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


def excitation_setpoints(ex, period: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """(t, q) of the excitation."""
    q = ex.setpoints(period)
    return np.arange(len(q)) * period, q


def select_excitations(names=None) -> list:
    """The named excitations (default all, the held-out one last), UserError
    for an unknown name."""
    known = {**EXCITATIONS, **HELD_OUT}
    if not names:
        return list(known.values())
    out = []
    for n in names:
        if n not in known:
            raise UserError(f"excitation {n!r}: unknown (known: {', '.join(known)})")
        out.append(known[n])
    return out


def write_excitation(ex, path, period: float = 0.01) -> Path:
    """The excitation as a setpoint file (docs/setpoint_files.md)."""
    # deferred: start-up cost (`v15 identify --help` lists the excitations; docs/runtime.md)
    from controller.setpoint_file import write_setpoints

    t, q = excitation_setpoints(ex, period)
    write_setpoints(path, t, q, header={
        "robot": "v15", "period_s": period, "created_by": f"v15 identify: excitation {ex.name}",
        "excitation": ex.header()})
    return Path(path)
