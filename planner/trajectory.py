"""The common trajectory types: a sampled trajectory (what the energy models
and the setpoint files consume) and the time-domain trajectory (a knot spline
plus the time-scaling factor omega).

Every trajectory offers ``duration``, ``n_joints``, ``sample(t)`` (joint
angles, speeds and accelerations at the given times) and
``setpoints(period)`` (the samples a fixed-rate planner sends, one per
period, the last at or just after the end; past the end the final state is
held).

>>> from planner.splines import c2_cubic
>>> traj = TimeDomainTrajectory(c2_cubic([0, 1], [[0.0], [1.0]]), omega=2.0)
>>> s = traj.setpoints(0.5)
>>> s.t.tolist(), s.q[:, 0].round(4).tolist()
([0.0, 0.5, 1.0, 1.5, 2.0], [0.0, 0.1562, 0.5, 0.8438, 1.0])
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from planner.splines import KnotSpline

__all__ = ["SampledTrajectory", "TimeDomainTrajectory", "Trajectory", "integration_samples",
           "period_grid"]


def period_grid(duration: float, period: float) -> np.ndarray:
    """0, period, 2 period, ... up to the first multiple >= duration.

    >>> period_grid(0.025, 0.01).tolist()
    [0.0, 0.01, 0.02, 0.03]
    """
    if period <= 0 or not math.isfinite(period):
        raise ValueError(f"period must be positive, got {period}")
    n = max(1, int(math.ceil(duration / period - 1e-9)))
    return np.arange(n + 1) * period


@dataclass(frozen=True)
class SampledTrajectory:
    """Samples of a trajectory: t (N,), q, qd and qdd (N, J); qdd may be None."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray | None = None

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def n_joints(self) -> int:
        return self.q.shape[1]

    def sample(self, t) -> "SampledTrajectory":
        """Linear interpolation at the times t (the end values held outside)."""
        t = np.asarray(t, float)

        def interp(a):
            return np.stack([np.interp(t, self.t, a[:, j]) for j in range(a.shape[1])], axis=1)

        qdd = None if self.qdd is None else interp(self.qdd)
        return SampledTrajectory(t, interp(self.q), interp(self.qd), qdd)

    def integration_samples(self, n: int) -> "SampledTrajectory":
        """The samples themselves when they carry accelerations (a setpoint
        file's lines, integrated line by line), else n interpolated ones."""
        if self.qdd is not None:
            return self
        return self.sample(self.t[0] + np.linspace(0.0, self.duration, int(n)))

    def resample(self, period: float) -> "SampledTrajectory":
        """Samples at a fixed period (see :func:`period_grid`)."""
        return self.sample(self.t[0] + period_grid(self.duration, period))

    setpoints = resample


def integration_samples(trajectory, n: int) -> SampledTrajectory:
    """Samples for an energy integral: the trajectory's own
    ``integration_samples`` if it has them, else n uniform samples."""
    if hasattr(trajectory, "integration_samples"):
        return trajectory.integration_samples(n)
    return trajectory.sample(np.linspace(0.0, trajectory.duration, int(n)))


class Trajectory(Protocol):
    """What the energy models accept."""

    @property
    def duration(self) -> float: ...

    @property
    def n_joints(self) -> int: ...

    def sample(self, t) -> SampledTrajectory: ...

    def setpoints(self, period: float) -> SampledTrajectory: ...


@dataclass(frozen=True)
class TimeDomainTrajectory:
    """A knot spline in scaled time tau and the motion time omega: t = omega tau."""

    spline: KnotSpline
    omega: float

    @property
    def duration(self) -> float:
        return float(self.omega)

    @property
    def n_joints(self) -> int:
        return self.spline.n_joints

    @property
    def kind(self) -> str:
        return self.spline.kind

    def sample(self, t, side: str = "right") -> SampledTrajectory:
        """Exact angles, speeds (dY/dtau / omega) and accelerations
        (d2Y/dtau2 / omega^2); times outside [0, omega] hold the end state.
        At a knot the interval on ``side`` gives the acceleration."""
        t = np.atleast_1d(np.asarray(t, float))
        w = float(self.omega)
        tau = np.clip(t / w, 0.0, 1.0)
        y, ys, yss = self.spline.evaluate(tau, side)
        outside = ((t < 0.0) | (t > w))[:, None]
        return SampledTrajectory(t, y, np.where(outside, 0.0, ys / w),
                                 np.where(outside, 0.0, yss / (w * w)))

    def integration_samples(self, n: int) -> SampledTrajectory:
        """n uniform samples plus, at every interior knot, its left and right
        limits (the same time twice), so that a trapezoidal integral over the
        samples takes a jump of acceleration at a knot exactly."""
        w = float(self.omega)
        uniform = np.linspace(0.0, w, int(n))
        knots = self.spline.tau[1:-1] * w
        right = self.sample(np.union1d(uniform, knots))
        if knots.size == 0:
            return right
        left = self.sample(knots, side="left")
        t = np.concatenate([right.t, left.t])
        # left limits sort before the right-hand samples at the same time
        order = np.lexsort((np.concatenate([np.ones(right.t.size), np.zeros(knots.size)]), t))
        cat = lambda a, b: np.concatenate([a, b])[order]  # noqa: E731
        return SampledTrajectory(t[order], cat(right.q, left.q), cat(right.qd, left.qd),
                                 cat(right.qdd, left.qdd))

    def setpoints(self, period: float) -> SampledTrajectory:
        return self.sample(period_grid(self.duration, period))

    def refined(self) -> "TimeDomainTrajectory":
        return TimeDomainTrajectory(self.spline.refined(), self.omega)

    def key(self) -> bytes:
        """Identifies the trajectory exactly (cache of identical trajectories)."""
        sp = self.spline
        return b"|".join([sp.kind.encode(), sp.tau.tobytes(), sp.values.tobytes(),
                          sp.slopes.tobytes(), np.float64(self.omega).tobytes()])
