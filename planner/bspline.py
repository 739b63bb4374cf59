"""Phase-space trajectories: per joint a uniform cubic B-spline curve
(theta(s), thetadot(s)) through control vertices V_i = (theta_i, thetadot_i).

Construction of a joint's full vertex list from the user's vertices
(docs/planner.md, "Phase space"):

- a vertex on the axis (thetadot = 0) is an *axis point*: the first and last
  vertex of a trajectory at rest, and any interior vertex (a crossing);
- the curve must meet the axis at right angles there. The device of
  planner.md is used everywhere: an axis point V_j is preceded by a vertex at
  its own angle (theta_j, alpha * thetadot of the user vertex before it) and
  followed by the mirrored vertex 2 V_j - V_{j-1}; at the ends the inserted
  vertex lies on the inside (alpha * thetadot of the user vertex beside it)
  and the phantom vertex is the mirror. alpha is ``axis_fraction``;
- phantom end vertices V_{-1} = 2 V_0 - V_1, V_{m+1} = 2 V_m - V_{m-1}
  interpolate the end vertices with zero curvature.

The curve then passes through every axis point with a vertical tangent and
zero curvature. Time along a segment is t = integral theta'(u) / thetadot(u)
du; where both vanish at a segment end the common factor is cancelled
exactly (L'Hopital). Acceleration is thetaddot = thetadot' thetadot / theta'.
With zero curvature at an axis point theta - theta_j grows like u^3 while
thetadot grows like u, so the acceleration there is singular (like t^-1/2,
integrable); the sampled trajectory takes accelerations from the sampled
velocities (see :class:`PhaseTrajectory`).

>>> c = PhaseCurve.from_vertices([(0.0, 1.0), (1.0, 1.0), (2.0, 1.0)])
>>> round(c.duration, 12)                    # constant speed 1 over 2 rad
2.0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from planner.trajectory import SampledTrajectory, period_grid

__all__ = [
    "BASIS",
    "PhaseCurve",
    "PhaseTrajectory",
    "basis",
    "expand_vertices",
    "limit_ratio",
    "phase_vertices",
]

# Q_i(u) = sum_k u^k * BASIS[k] @ [V_{i-3}, V_{i-2}, V_{i-1}, V_i]
BASIS = np.array([
    [1.0, 4.0, 1.0, 0.0],
    [-3.0, 0.0, 3.0, 0.0],
    [3.0, -6.0, 3.0, 0.0],
    [-1.0, 3.0, -3.0, 1.0],
]) / 6.0

_GAUSS_U, _GAUSS_W = np.polynomial.legendre.leggauss(6)
_GAUSS_U = 0.5 * (_GAUSS_U + 1.0)
_GAUSS_W = 0.5 * _GAUSS_W


def basis(u) -> np.ndarray:
    """(b0, b1, b2, b3) of planner.md at u, shape (4, N); b0 multiplies V_i,
    b3 multiplies V_{i-3}.

    >>> basis([0.0]).ravel().round(4).tolist()
    [0.0, 0.1667, 0.6667, 0.1667]
    """
    u = np.atleast_1d(np.asarray(u, float))
    b0 = u**3 / 6.0
    b1 = (1 + 3 * u + 3 * u**2 - 3 * u**3) / 6.0
    b2 = (4 - 6 * u**2 + 3 * u**3) / 6.0
    b3 = (1 - 3 * u + 3 * u**2 - u**3) / 6.0
    return np.stack([b0, b1, b2, b3])


def _polyval(c: np.ndarray, u) -> np.ndarray:
    """Power-basis coefficients c[..., k] (ascending) at u."""
    out = np.zeros(np.broadcast(c[..., 0], u).shape)
    for k in range(c.shape[-1] - 1, -1, -1):
        out = out * u + c[..., k]
    return out


def _deriv(c: np.ndarray) -> np.ndarray:
    k = np.arange(1, c.shape[-1])
    return c[..., 1:] * k


def _divide_root(c: np.ndarray, root: float) -> np.ndarray:
    """Quotient of the polynomial c by (u - root), dropping the remainder."""
    n = c.shape[-1] - 1
    q = np.zeros(c.shape[:-1] + (n,))
    acc = c[..., n]
    for k in range(n - 1, -1, -1):
        q[..., k] = acc
        acc = c[..., k] + root * acc
    return q


def _small(c: np.ndarray, value) -> np.ndarray:
    scale = 1.0 + np.max(np.abs(c), axis=-1)
    return np.abs(value) <= 1e-10 * scale


def limit_ratio(num: np.ndarray, den: np.ndarray, root: float) -> tuple[np.ndarray, np.ndarray]:
    """Cancel common factors (u - root) of num and den while both vanish at
    root (L'Hopital, exactly); returns the reduced (num, den), padded to the
    original lengths so that they can be evaluated anywhere.

    >>> n, d = limit_ratio(np.array([0.0, 2.0, 3.0]), np.array([0.0, 4.0]), 0.0)
    >>> float(_polyval(n, 0.0) / _polyval(d, 0.0))   # (2u + 3u^2) / 4u -> 1/2
    0.5
    """
    for _ in range(3):
        if num.shape[-1] < 2 or den.shape[-1] < 2:
            break
        if not (_small(num, _polyval(num, root)) and _small(den, _polyval(den, root))):
            break
        num, den = _divide_root(num, root), _divide_root(den, root)
    return num, den


def phase_vertices(vertices) -> np.ndarray:
    """The user vertices of a phase curve as an (m+1) x 2 array of finite
    (theta, thetadot) pairs, m >= 1 (ValueError otherwise)."""
    v = np.asarray(vertices, float)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 2:
        raise ValueError("a phase curve needs at least two (theta, thetadot) vertices")
    if not np.all(np.isfinite(v)):
        raise ValueError("phase vertices must be finite")
    return v


def expand_vertices(vertices, axis_fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The full vertex list (phantoms and axis-point vertices inserted) and,
    for each user vertex, its index in that list.

    >>> full, idx = expand_vertices([(0.0, 0.0), (0.1, 0.2), (0.2, 0.0)])
    >>> full.tolist()
    [[0.0, -0.1], [0.0, 0.0], [0.0, 0.1], [0.1, 0.2], [0.2, 0.1], [0.2, 0.0], [0.2, -0.1]]
    >>> idx.tolist()
    [1, 3, 5]
    """
    v = phase_vertices(vertices)
    m = v.shape[0] - 1
    out: list[np.ndarray] = []
    index = []
    for j in range(m + 1):
        on_axis = v[j, 1] == 0.0
        if on_axis and j > 0:
            # vertex before the axis point at its own angle
            out.append(np.array([v[j, 0], axis_fraction * v[j - 1, 1]]))
        index.append(len(out))
        out.append(v[j].copy())
        if on_axis and 0 < j < m:
            out.append(2.0 * v[j] - out[-2])       # mirrored follower
        elif on_axis and j == 0:
            out.append(np.array([v[0, 0], axis_fraction * v[1, 1]]))
    full = np.array(out)
    full = np.vstack([2.0 * full[0] - full[1], full, 2.0 * full[-1] - full[-2]])
    return full, np.asarray(index) + 1


@dataclass(frozen=True)
class PhaseCurve:
    """One joint's B-spline curve on its full vertex list (phantoms included).

    Segment i (0-based) runs over the vertices i .. i+3 of the full list;
    ``theta`` and ``thetadot`` hold its power-basis coefficients (S, 4).
    """

    vertices: np.ndarray
    user_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    points_per_segment: int = 64

    @classmethod
    def from_vertices(cls, vertices, axis_fraction: float = 0.5,
                      points_per_segment: int = 64) -> "PhaseCurve":
        full, idx = expand_vertices(vertices, axis_fraction)
        return cls(full, idx, points_per_segment)

    @property
    def n_segments(self) -> int:
        return self.vertices.shape[0] - 3

    @cached_property
    def _coef(self) -> tuple[np.ndarray, np.ndarray]:
        V = self.vertices
        S = self.n_segments
        idx = np.arange(S)[:, None] + np.arange(4)[None, :]
        th = V[idx, 0] @ BASIS.T   # (S, 4) ascending powers
        td = V[idx, 1] @ BASIS.T
        return th, td

    @property
    def theta(self) -> np.ndarray:
        return self._coef[0]

    @property
    def thetadot(self) -> np.ndarray:
        return self._coef[1]

    @property
    def stationary(self) -> bool:
        """All vertices at one angle at rest: the joint does not move."""
        V = self.vertices
        return bool(np.all(V[:, 1] == 0.0) and np.ptp(V[:, 0]) == 0.0)

    def point(self, seg, u) -> tuple[np.ndarray, np.ndarray]:
        """(theta, thetadot) on segment(s) seg at local u."""
        seg = np.asarray(seg)
        return _polyval(self.theta[seg], u), _polyval(self.thetadot[seg], u)

    def derivatives(self, seg, u) -> tuple[np.ndarray, np.ndarray]:
        """(theta', thetadot') with respect to u."""
        seg = np.asarray(seg)
        return _polyval(_deriv(self.theta)[seg], u), _polyval(_deriv(self.thetadot)[seg], u)

    @cached_property
    def _rate(self) -> tuple[np.ndarray, np.ndarray]:
        """dt/du = theta' / thetadot per segment as reduced (num, den)
        polynomials: common factors at axis points cancelled."""
        num, den = _deriv(self.theta), self.thetadot.copy()
        nums, dens = [], []
        for s in range(self.n_segments):
            n_, d_ = num[s], den[s]
            for root in (0.0, 1.0):
                n_, d_ = limit_ratio(n_, d_, root)
            nums.append(np.pad(n_, (0, 3 - n_.size)))
            dens.append(np.pad(d_, (0, 4 - d_.size)))
        return np.array(nums), np.array(dens)

    def dt_du(self, seg, u) -> np.ndarray:
        """theta'/thetadot on segment(s) seg at u (finite at axis points)."""
        n_, d_ = self._rate
        seg = np.asarray(seg)
        return _polyval(n_[seg], u) / _polyval(d_[seg], u)

    def axis_limit(self, seg: int, end: int) -> float:
        """lim thetadot / theta' at u = end (0 or 1) of a segment, by
        L'Hopital: a1 / (2 b2) for thetadot = a1 u + ..., theta = b0 + b2 u^2 + ...
        (inf where theta' vanishes faster, as at a zero-curvature axis point)."""
        num, den = limit_ratio(self.thetadot[seg], _deriv(self.theta)[seg], float(end))
        d = _polyval(den, float(end))
        n = _polyval(num, float(end))
        if _small(den, d):
            if _small(num, n):
                return float("nan")
            # the sign of the limit: the ratio just inside the segment
            inside = float(end) + (1e-6 if end == 0 else -1e-6)
            side = _polyval(num, inside) / _polyval(den, inside)
            return float(np.copysign(np.inf, side))
        return float(n / d)

    def acceleration(self, seg, u) -> np.ndarray:
        """thetaddot = thetadot' * thetadot / theta' (= thetadot' / (dt/du))."""
        _, tdd = self.derivatives(seg, u)
        with np.errstate(divide="ignore", invalid="ignore"):
            return tdd / self.dt_du(seg, u)

    def problems(self) -> list[str]:
        """Why the curve is not a valid motion (empty if valid): time must run
        forward (theta' and thetadot of the same sign) and stay finite."""
        if self.stationary:
            return []
        out = []
        n_, d_ = self._rate
        u = np.linspace(0.0, 1.0, 33)
        for s in range(self.n_segments):
            den = _polyval(d_[s], u)
            if np.any(_small(d_[s], den)):
                out.append(f"segment {s}: meets the thetadot = 0 axis without a right angle "
                           "(time along it diverges)")
                continue
            rate = _polyval(n_[s], u) / den
            # rate vanishes at a zero-curvature axis point: allow rounding there
            if np.any(rate < -1e-9 * np.max(np.abs(rate))) or not np.all(np.isfinite(rate)):
                out.append(f"segment {s}: motion runs against the sign of its velocity")
        return out

    @cached_property
    def timeline(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, theta, thetadot, s) at ``points_per_segment`` steps of u per
        segment, t from the integral of dt/du (6-point Gauss per step)."""
        S, K = self.n_segments, self.points_per_segment
        if self.stationary:
            th = self.vertices[0, 0]
            return (np.array([0.0]), np.array([th]), np.array([0.0]), np.array([0.0]))
        edges = np.linspace(0.0, 1.0, K + 1)
        h = np.diff(edges)
        ug = edges[:-1, None] + h[:, None] * _GAUSS_U[None, :]          # (K, G)
        seg = np.arange(S)[:, None, None]
        rate = self.dt_du(seg, ug[None, :, :])                         # (S, K, G)
        dt = (rate * _GAUSS_W[None, None, :]).sum(axis=2) * h[None, :]  # (S, K)
        t = np.concatenate([[0.0], np.cumsum(dt.ravel())])
        s_all = np.concatenate([np.arange(S)[:, None] + edges[None, :-1], [[S]]], axis=None)
        seg_i = np.minimum(s_all.astype(int), S - 1)
        u_loc = s_all - seg_i
        th, td = self.point(seg_i, u_loc)
        return t, th, td, s_all

    @property
    def duration(self) -> float:
        """The joint's own time along its curve."""
        return float(self.timeline[0][-1])


@dataclass(frozen=True)
class PhaseTrajectory:
    """All joints' phase curves and the prescribed motion time.

    Execution (planner.md): each joint's time axis is scaled by (prescribed
    time / its own time) and its velocities divided by the same factor; joints
    are then sampled together by linear interpolation of their saved
    (t, theta, thetadot). With ``duration=None`` the slowest joint sets the
    time. Accelerations are the central differences of the sampled velocities
    (the exact ones are singular at axis points).
    """

    curves: tuple[PhaseCurve, ...]
    prescribed: float | None = None

    @property
    def n_joints(self) -> int:
        return len(self.curves)

    @property
    def own_durations(self) -> np.ndarray:
        return np.array([c.duration for c in self.curves])

    @property
    def duration(self) -> float:
        if self.prescribed is not None:
            return float(self.prescribed)
        return float(np.max(self.own_durations))

    def problems(self) -> list[str]:
        out = []
        for j, c in enumerate(self.curves):
            out += [f"joint {j + 1} {p}" for p in c.problems()]
        if not out and self.duration <= 0.0:
            out.append("no joint moves and no motion time is prescribed")
        return out

    @property
    def valid(self) -> bool:
        return not self.problems()

    def scale_factors(self) -> np.ndarray:
        """Prescribed time / own time per joint (1 for a joint that does not move)."""
        own = self.own_durations
        T = self.duration
        return np.where(own > 0.0, T / np.where(own > 0.0, own, 1.0), 1.0)

    def sample(self, t) -> SampledTrajectory:
        t = np.atleast_1d(np.asarray(t, float))
        f = self.scale_factors()
        q = np.empty((t.size, self.n_joints))
        qd = np.empty_like(q)
        for j, c in enumerate(self.curves):
            tt, th, td, _ = c.timeline
            if tt.size == 1:
                q[:, j], qd[:, j] = th[0], 0.0
                continue
            q[:, j] = np.interp(t, f[j] * tt, th)
            qd[:, j] = np.interp(t, f[j] * tt, td / f[j])
        qdd = np.gradient(qd, t, axis=0) if t.size >= 3 else np.zeros_like(qd)
        return SampledTrajectory(t, q, qd, qdd)

    def setpoints(self, period: float) -> SampledTrajectory:
        return self.sample(period_grid(self.duration, period))

    def key(self) -> bytes:
        parts = [c.vertices.tobytes() for c in self.curves]
        return b"phase|" + b"|".join(parts) + np.float64(self.prescribed or -1.0).tobytes()
