"""Phase-space trajectories as MDP stages: each joint's user vertices (the
control vertices of planner.md's tables, ends included) are its stages; the
derived vertices (phantoms, the neighbours that make axis points
perpendicular) follow them.

Axis device (how a curve meets the thetadot = 0 axis at an axis point: a rest
end or a crossing), ``axis_device``:

- ``"flat"``: planner.md's device (:func:`planner.bspline.expand_vertices`):
  a vertex at the axis point's own angle before it, its mirror through the
  axis point after it; the curve passes through the axis point with zero
  curvature, so the acceleration there is singular (like t^-1/2);
- ``"curved"`` (:func:`expand_curved`): the two neighbours of the axis
  point are mirrored *across the axis*, at ``axis_offset`` of the way to the
  nearer neighbouring stage, and the axis control vertex sits half that
  offset beyond the user's vertex, so that the curve meets the axis exactly
  at the user's vertex, at a right angle, with finite curvature: the
  acceleration there is finite (a time-domain turn or start at rest has the
  same shape, thetadot ~ sqrt(theta - theta_j)).

Sampling for the energy (docs/planner.md, "MDP in phase space"): the exact
acceleration of a phase-space curve is singular at every axis point, so a
sampled peak torque grows without bound as the samples get denser. The
trajectories the phase-space methods evaluate
(:class:`PeriodSampledPhaseTrajectory`) are therefore sampled for the
energy model at the controller period (the problem's ``[energy].period``,
10 ms): the accelerations, peak torque and admissibility are those of the
setpoint stream the controller is given, whatever the motion time. The
closed-loop model uses the setpoints anyway and is not affected.

>>> from planner.problem import load_problem
>>> p = load_problem("three-link")
>>> traj = phase_trajectory(p, p.phase_vertices)
>>> s = traj.integration_samples(401)
>>> round(float(s.t[1] - s.t[0]), 4) <= 0.01, [v.shape[0] for v in user_vertices(traj)]
(True, [6, 6, 6])
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from planner.bspline import PhaseCurve, PhaseTrajectory, expand_vertices, phase_vertices
from planner.trajectory import SampledTrajectory

__all__ = [
    "AXIS_DEVICES",
    "PeriodSampledPhaseTrajectory",
    "StagedPhaseCurve",
    "TIMINGS",
    "crossings",
    "expand_curved",
    "joint_curve",
    "phase_trajectory",
    "user_vertices",
]


AXIS_DEVICES = ("curved", "flat")
TIMINGS = ("stretch", "own")


def expand_curved(vertices, axis_fraction: float = 0.5,
                  axis_offset: float = 1.0 / 6.0) -> tuple[np.ndarray, np.ndarray]:
    """The full vertex list of the curved axis device and, per user vertex,
    the index of its control vertex.

    An axis point (theta_j, 0) with g the signed gap to the nearer
    neighbouring user vertex, b = axis_offset * g and v the velocity of the
    user vertex on its arc (before it; after it at the start) gets
    ``(theta_j + b, alpha v), (theta_j - b / 2, 0), (theta_j + b, -alpha v)``
    (in the order of the curve; at the ends the outer one is the phantom).
    The curve point at the axis is (A + 4 C + B) / 6 = (theta_j, 0).
    An end that is not at rest gets the interpolating phantom 2 V_0 - V_1.

    >>> full, idx = expand_curved([(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)], axis_offset=0.5)
    >>> full.tolist()
    [[0.5, -0.5], [-0.25, 0.0], [0.5, 0.5], [1.0, 1.0], [1.5, 0.5], [2.25, 0.0], [1.5, -0.5]]
    >>> idx.tolist()
    [1, 3, 5]
    """
    v = phase_vertices(vertices)
    m = v.shape[0] - 1
    out: list[np.ndarray] = []
    index = []
    for j in range(m + 1):
        th, td = v[j]
        if td != 0.0:
            index.append(len(out))
            out.append(v[j].copy())
            continue
        gaps = [v[k, 0] - th for k in (j - 1, j + 1) if 0 <= k <= m]
        same_side = all(g > 0 for g in gaps) or all(g < 0 for g in gaps)
        b = axis_offset * min(gaps, key=abs) if same_side else 0.0
        speed = axis_fraction * (v[j - 1, 1] if j > 0 else v[1, 1])
        outer = np.array([th + b, speed])
        inner = np.array([th + b, -speed])
        control = np.array([th - 0.5 * b, 0.0])
        if j == 0:
            out += [inner, control]
            index.append(len(out) - 1)
            out.append(outer)
        else:
            out += [outer, control]
            index.append(len(out) - 1)
            out.append(inner)
    full = np.array(out)
    if v[0, 1] != 0.0:
        full = np.vstack([2.0 * full[0] - full[1], full])
        index = [i + 1 for i in index]
    if v[-1, 1] != 0.0:
        full = np.vstack([full, 2.0 * full[-1] - full[-2]])
    return full, np.asarray(index)


@dataclass(frozen=True)
class StagedPhaseCurve(PhaseCurve):
    """A phase curve that remembers its user vertices (its stages)."""

    stages: np.ndarray | None = None
    device: str = "flat"


@dataclass(frozen=True)
class PeriodSampledPhaseTrajectory(PhaseTrajectory):
    """A phase-space trajectory sampled for its energy at ``sample_period``
    (uniform samples over the motion, spacing at most the period).

    ``timing`` (free time only; a prescribed time always scales every joint
    to it): ``"stretch"`` scales every joint to the slowest joint's time;
    ``"own"`` runs every joint on its own time from the start, a joint that
    arrives first resting at its end state until the slowest one arrives.
    """

    sample_period: float = 0.01
    timing: str = "stretch"

    def scale_factors(self) -> np.ndarray:
        if self.timing == "own" and self.prescribed is None:
            return np.ones(self.n_joints)
        return super().scale_factors()

    def integration_samples(self, n: int) -> SampledTrajectory:
        T = self.duration
        k = max(2, int(math.ceil(T / self.sample_period - 1e-9)))
        return self.sample(np.linspace(0.0, T, k + 1))

    def key(self) -> bytes:
        return (super().key() + b"|dt" + np.float64(self.sample_period).tobytes()
                + b"|" + self.timing.encode())


def build_curve(vertices, device: str = "curved", axis_fraction: float = 0.5,
                axis_offset: float = 1.0 / 6.0, points_per_segment: int = 64) -> StagedPhaseCurve:
    """One joint's curve from its user vertices with the given axis device."""
    v = np.asarray(vertices, float)
    if device == "flat":
        full, idx = expand_vertices(v, axis_fraction)
    elif device == "curved":
        full, idx = expand_curved(v, axis_fraction, axis_offset)
    else:
        raise ValueError(f"axis device {device!r} is not one of {', '.join(AXIS_DEVICES)}")
    return StagedPhaseCurve(full, idx, int(points_per_segment), v.copy(), device)


def joint_curve(problem, vertices, device: str = "curved",
                axis_offset: float = 1.0 / 6.0) -> StagedPhaseCurve:
    """One joint's curve from its user vertices, with the problem's axis
    fraction and integration points."""
    return build_curve(vertices, device, problem.axis_fraction, axis_offset,
                       problem.points_per_segment)


def phase_trajectory(problem, vertices: Sequence | None, curves: Sequence | None = None,
                     sample_period: float | None = None, device: str = "curved",
                     axis_offset: float = 1.0 / 6.0,
                     timing: str = "stretch") -> PeriodSampledPhaseTrajectory:
    """The trajectory of user vertices (one array per joint); ``curves``
    may hold already built curves (None where one is to be built);
    ``timing`` as for :class:`PeriodSampledPhaseTrajectory`."""
    if timing not in TIMINGS:
        raise ValueError(f"phase timing {timing!r} is not one of {', '.join(TIMINGS)}")
    n = len(curves) if vertices is None else len(vertices)
    built = []
    for j in range(n):
        c = None if curves is None else curves[j]
        built.append(c if c is not None else joint_curve(problem, vertices[j], device,
                                                         axis_offset))
    dt = problem.energy.period if sample_period is None else float(sample_period)
    return PeriodSampledPhaseTrajectory(tuple(built),
                                        None if problem.free_time else problem.time_initial,
                                        dt, timing)


def user_vertices(traj: PhaseTrajectory) -> tuple[np.ndarray, ...]:
    """Each joint's user vertices (its stages)."""
    out = []
    for c in traj.curves:
        stages = getattr(c, "stages", None)
        if stages is not None:
            out.append(np.asarray(stages, float).copy())
            continue
        if c.user_index.size == 0:
            raise ValueError("the phase curve was built from a full vertex list: "
                             "its stages are unknown")
        out.append(c.vertices[c.user_index].copy())
    return tuple(out)


def crossings(vertices) -> np.ndarray:
    """Which user vertices are interior axis points (crossings)."""
    v = np.asarray(vertices, float)
    out = v[:, 1] == 0.0
    out[0] = out[-1] = False
    return out
