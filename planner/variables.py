"""The optimisation variables of a time-domain trajectory and their mapping
to and from the knot spline.

Vector layout (joint-major): the interior knot values of joint 1, of joint
2, ...; then, for the C1 cubic and the quartic, the interior knot slopes
d(theta)/d(tau) in the same order; then omega when the time is free. The end
knots are fixed by the start and end states; their slopes are omega times
the end velocities (zero at rest).

>>> from planner.splines import c2_cubic
>>> from planner.trajectory import TimeDomainTrajectory
>>> traj = TimeDomainTrajectory(c2_cubic([0, 0.5, 1], [[0.0], [0.4], [1.0]]), 2.0)
>>> v = TimeDomainVariables.for_trajectory(traj, free_time=True)
>>> v.size, v.encode(traj).tolist()
(2, [0.4, 2.0])
>>> v.decode([0.5, 3.0]).spline.values[:, 0].tolist()
[0.0, 0.5, 1.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.splines import build_spline
from planner.trajectory import TimeDomainTrajectory

__all__ = ["TimeDomainVariables"]


@dataclass(frozen=True)
class TimeDomainVariables:
    """Maps x <-> :class:`TimeDomainTrajectory` for one knot vector."""

    kind: str
    tau: np.ndarray
    q_start: np.ndarray
    q_end: np.ndarray
    qd_start: np.ndarray
    qd_end: np.ndarray
    free_time: bool
    omega: float            # the fixed time (or the initial one when free)

    @classmethod
    def for_trajectory(cls, traj: TimeDomainTrajectory, free_time: bool,
                       qd_start=None, qd_end=None) -> "TimeDomainVariables":
        sp = traj.spline
        J = sp.n_joints
        w = float(traj.omega)
        qd0 = np.asarray(sp.slopes[0] / w if qd_start is None else qd_start, float)
        qd1 = np.asarray(sp.slopes[-1] / w if qd_end is None else qd_end, float)
        return cls(sp.kind, sp.tau.copy(), sp.values[0].copy(), sp.values[-1].copy(),
                   qd0.reshape(J), qd1.reshape(J), bool(free_time), w)

    @property
    def n_joints(self) -> int:
        return self.q_start.size

    @property
    def n_interior(self) -> int:
        return self.tau.size - 2

    @property
    def has_slopes(self) -> bool:
        return self.kind != "c2"

    @property
    def size(self) -> int:
        n = self.n_interior * self.n_joints * (2 if self.has_slopes else 1)
        return n + (1 if self.free_time else 0)

    def encode(self, traj: TimeDomainTrajectory) -> np.ndarray:
        sp = traj.spline
        parts = [sp.values[1:-1].T.ravel()]
        if self.has_slopes:
            parts.append(sp.slopes[1:-1].T.ravel())
        if self.free_time:
            parts.append([float(traj.omega)])
        return np.concatenate(parts).astype(float)

    def decode(self, x) -> TimeDomainTrajectory:
        x = np.asarray(x, float)
        if x.size != self.size:
            raise ValueError(f"expected {self.size} variables, got {x.size}")
        n, J = self.n_interior, self.n_joints
        w = float(x[-1]) if self.free_time else self.omega
        values = np.vstack([self.q_start, x[: n * J].reshape(J, n).T, self.q_end])
        slopes = np.zeros_like(values)
        if self.has_slopes:
            slopes[1:-1] = x[n * J: 2 * n * J].reshape(J, n).T
        slopes[0], slopes[-1] = w * self.qd_start, w * self.qd_end
        return TimeDomainTrajectory(build_spline(self.kind, self.tau, values, slopes), w)

    def refined_trajectory(self, x) -> tuple["TimeDomainVariables", np.ndarray]:
        """Halve every knot interval (same curve): the new variables and x."""
        traj = self.decode(x).refined()
        new = TimeDomainVariables(self.kind, traj.spline.tau.copy(), self.q_start, self.q_end,
                                  self.qd_start, self.qd_end, self.free_time, float(traj.omega))
        return new, new.encode(traj)
