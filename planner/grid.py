"""Grids of the modified dynamic programming (MDP): the points of a stage,
shifting and tightening between passes, the phase-space tessellation and
its clipping rules, and the rule that ends the passes.

Time domain: every coordinate of a stage (a joint angle, or the time scale
of the terminal stage) is a :class:`Lattice` ``base + k * step`` with an
integer k, so that grid points met again after a shift are the same floats
bit for bit and the evaluation cache answers them.

Phase space: a stage is a control vertex; :func:`tessellate` puts its points
on the line through its zeroth vertex perpendicular to the chord between
its neighbours' zeroth vertices (a crossing vertex moves along the theta
axis only), or on a two-dimensional grid, and clips them into the stage's
:func:`region` (no overlap in theta with the neighbours' regions, no
crossing of the thetadot = 0 axis, crossings stay on the axis).

>>> offsets(5)
[0, -1, 1, -2, 2]
>>> s = PassSchedule(rel_tol=0.01)
>>> s.decide(100.0, 100.0, moved=False)          # nothing found yet: tighten
'tighten'
>>> s.decide(100.0, 90.0, moved=True), s.decide(90.0, 90.0, moved=False)
('shift', 'tighten')
>>> s.decide(90.0, 89.99, moved=True)            # a level that gains < 1 %
'stop'
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Lattice",
    "PassSchedule",
    "Region",
    "offsets",
    "region",
    "stage_offsets",
    "tessellate",
]


def offsets(q: int) -> list[int]:
    """Grid offsets of q points (q odd), the zeroth point first."""
    if q < 1 or q % 2 == 0:
        raise ValueError(f"points per joint must be odd and at least 1, got {q}")
    out = [0]
    for k in range(1, q // 2 + 1):
        out += [-k, k]
    return out


def stage_offsets(counts) -> list[tuple[int, ...]]:
    """All offset tuples of a stage with counts[c] points along coordinate c,
    the zeroth point (all zeros) first.

    >>> stage_offsets([3, 1])
    [(0, 0), (-1, 0), (1, 0)]
    """
    return list(itertools.product(*(offsets(q) for q in counts)))


@dataclass
class Lattice:
    """Coordinates ``base + (center + offset) * step`` with integer indices.

    Shifting moves ``center`` by the optimum's offsets; tightening by an
    integer factor multiplies the indices and divides the step, so that old
    points stay on the new lattice (exactly, for powers of two).
    """

    base: np.ndarray        # (...,) float
    center: np.ndarray      # (...,) int
    step: np.ndarray        # (...,) float, or broadcastable

    @classmethod
    def around(cls, values, step) -> "Lattice":
        values = np.asarray(values, float)
        return cls(values.copy(), np.zeros(values.shape, dtype=np.int64),
                   np.broadcast_to(np.asarray(step, float), values.shape).copy())

    def value(self, offset) -> np.ndarray:
        return self.base + (self.center + np.asarray(offset, dtype=np.int64)) * self.step

    @property
    def current(self) -> np.ndarray:
        return self.value(np.zeros_like(self.center))

    def shift(self, offset) -> None:
        self.center = self.center + np.asarray(offset, dtype=np.int64)

    def tighten(self, factor: int) -> None:
        self.center = self.center * int(factor)
        self.step = self.step / float(factor)


class PassSchedule:
    """When to shift, tighten or stop (planner.md: shift the grid while the
    optimum moves, tighten it when the optimum goes through the zeroth
    points, stop at a relative tolerance).

    A *level* is the run of passes at one spacing. After every pass:
    ``shift`` if the optimum moved and the pass gained at least ``rel_tol``
    (relative); otherwise the level ends: ``stop`` if the whole level gained
    less than ``rel_tol`` relative to its start (``patience`` levels in a
    row) and an earlier pass has already improved the trajectory, else
    ``tighten`` (a grid too coarse to find anything is tightened until it
    does, down to the caller's minimum spacing).
    """

    def __init__(self, rel_tol: float = 0.01, patience: int = 1) -> None:
        if not rel_tol >= 0.0:
            raise ValueError(f"relative tolerance must be >= 0, got {rel_tol}")
        if patience < 1:
            raise ValueError(f"patience must be at least 1, got {patience}")
        self.rel_tol = float(rel_tol)
        self.patience = int(patience)
        self.level_start: float | None = None
        self.improved = False
        self.small_levels = 0

    @staticmethod
    def _gain(before: float, after: float) -> float:
        return (before - after) / max(abs(before), 1e-300)

    def decide(self, before: float, after: float, moved: bool) -> str:
        if self.level_start is None:
            self.level_start = before
        improved_before = self.improved
        self.improved = self.improved or after < before
        if moved and self._gain(before, after) >= self.rel_tol:
            return "shift"
        level_gain = self._gain(self.level_start, after)
        if level_gain < self.rel_tol and (improved_before or after < self.level_start):
            self.small_levels += 1
            if self.small_levels >= self.patience:
                return "stop"
        else:
            self.small_levels = 0
        self.level_start = after
        return "tighten"


# ---------------------------------------------------------------- phase space


@dataclass(frozen=True)
class Region:
    """Where a stage's points may lie: theta in [theta_lo, theta_hi]; with
    ``sign`` +1 (-1) thetadot at least (at most) ``thetadot_min`` (- it);
    ``sign`` 0: on the axis (a crossing)."""

    theta_lo: float
    theta_hi: float
    sign: int
    thetadot_min: float

    def contains(self, p, tol: float = 1e-12) -> bool:
        th, td = float(p[0]), float(p[1])
        if not (self.theta_lo - tol <= th <= self.theta_hi + tol):
            return False
        if self.sign == 0:
            return td == 0.0
        return self.sign * td >= self.thetadot_min - tol

    def clamp(self, p) -> np.ndarray:
        """The nearest point of the region (a box: clamp each coordinate)."""
        th = min(max(float(p[0]), self.theta_lo), self.theta_hi)
        if self.sign == 0:
            return np.array([th, 0.0])
        td = self.sign * max(self.sign * float(p[1]), self.thetadot_min)
        return np.array([th, td])


def region(vertices, j: int, margin: float = 0.1) -> Region:
    """The clipping region of stage j (an interior vertex) of one joint.

    (a) theta stays on its own side of the midpoints to the zeroth vertices
    of both neighbouring stages, short of each midpoint by ``margin`` of the
    half gap, so neighbouring regions never overlap (no backwards motion);
    a neighbour at the same angle freezes theta. (b) thetadot keeps its sign
    and stays at least ``margin`` of its zeroth magnitude away from the axis.
    (c) a vertex on the axis (a crossing) stays on it.
    """
    v = np.asarray(vertices, float)
    th, td = v[j]
    lo, hi = -math.inf, math.inf
    for k in (j - 1, j + 1):
        other = v[k, 0]
        bound = th + (1.0 - margin) * 0.5 * (other - th)
        if other > th:
            hi = min(hi, bound)
        elif other < th:
            lo = max(lo, bound)
        else:
            lo, hi = max(lo, th), min(hi, th)
    if td == 0.0:
        return Region(lo, hi, 0, 0.0)
    return Region(lo, hi, 1 if td > 0 else -1, margin * abs(td))


def _line_interval(p0, direction, reg: Region) -> tuple[float, float]:
    """Parameter range [s_lo, s_hi] of p0 + s * direction inside the region."""
    s_lo, s_hi = -math.inf, math.inf

    def bound(a, b, lo, hi):
        # lo <= a + s b <= hi
        nonlocal s_lo, s_hi
        if b == 0.0:
            return
        x, y = (lo - a) / b, (hi - a) / b
        s_lo, s_hi = max(s_lo, min(x, y)), min(s_hi, max(x, y))

    bound(p0[0], direction[0], reg.theta_lo, reg.theta_hi)
    if reg.sign != 0:
        # sign * (td0 + s d) >= thetadot_min
        bound(reg.sign * p0[1], reg.sign * direction[1], reg.thetadot_min, math.inf)
    return min(s_lo, 0.0), max(s_hi, 0.0)


def _dedupe(points: list[np.ndarray]) -> list[np.ndarray]:
    out, seen = [], set()
    for p in points:
        key = (float(p[0]), float(p[1]))
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


def tessellate(vertices, j: int, delta: float, q: int, mode: str = "1d",
               margin: float = 0.1) -> list[np.ndarray]:
    """The points of stage j (an interior vertex of one joint), the zeroth
    vertex first, clipped into :func:`region` and without duplicates.

    ``mode="1d"``: along the perpendicular to the chord between the
    neighbours' zeroth vertices, at 0, -delta, +delta, -2 delta, ...
    (a crossing: along the theta axis); points beyond the region are moved
    back along the line to its edge. ``mode="2d"``: a q x q grid of spacing
    delta in (theta, thetadot), clamped into the region (a crossing: the q
    points along theta).

    >>> pts = tessellate([(0.0, 0.0), (0.5, 1.0), (1.0, 0.0)], 1, 0.25, 3)
    >>> [p.round(3).tolist() for p in pts]     # chord horizontal: thetadot moves
    [[0.5, 1.0], [0.5, 0.75], [0.5, 1.25]]
    """
    v = np.asarray(vertices, float)
    p0 = v[j].copy()
    reg = region(v, j, margin)
    ks = offsets(q)
    crossing = reg.sign == 0
    if mode == "1d" or crossing:
        if crossing:
            direction = np.array([1.0, 0.0])
        else:
            chord = v[j + 1] - v[j - 1]
            n = np.array([-chord[1], chord[0]])
            norm = math.hypot(*n)
            # neighbours at one point: no chord, move in thetadot
            direction = n / norm if norm > 0 else np.array([0.0, 1.0])
            if direction[1] < 0 or (direction[1] == 0 and direction[0] < 0):
                direction = -direction      # a fixed orientation: + raises thetadot
        s_lo, s_hi = _line_interval(p0, direction, reg)
        pts = []
        for k in ks:
            s = min(max(k * delta, s_lo), s_hi)
            p = p0 + s * direction if s != 0.0 else p0.copy()
            if crossing:
                p[1] = 0.0
            pts.append(p)
        return _dedupe(pts)
    if mode != "2d":
        raise ValueError(f"tessellation {mode!r} is not '1d' or '2d'")
    pts = [p0.copy() if (a, b) == (0, 0) else reg.clamp(p0 + delta * np.array([a, b]))
           for a, b in itertools.product(ks, ks)]
    return _dedupe(pts)
