"""A direction-set minimiser (Powell's) whose line searches evaluate their
points in batches: every probe of one line search goes to the cost at once,
so an evaluator with a process pool or Dask runs them side by side
(collocation's closed-loop polish, :mod:`planner.collocation`). The search
depends only on the cost's values, never on how many workers computed
them: one worker and two give the same result.

One line search along direction d from x with step s: the probes
``x + a s d`` for ``a`` in ``PROBES`` (both signs, three lengths) in one batch;
if the best beats x, the vertex of the parabola through it and its two
neighbours on the line (x itself among them) is tried too (a batch of one),
and the step doubles when the best was the farthest probe; if none beats x,
the step halves. After every sweep over the directions the sweep's net move
replaces the direction of the largest decrease (Powell's rule), normalised.
The search stops when the budget is spent, or when a sweep gains less than
``ftol`` (relative) with every step below ``xtol``.

>>> import numpy as np
>>> def costs(xs):
...     return [float((x[0] - 1.0) ** 2 + 10.0 * (x[1] + 0.5) ** 2) for x in xs]
>>> x, f, used = minimise(costs, np.zeros(2), budget=200)
>>> np.round(x, 3).tolist(), f < 1e-6
([1.0, -0.5], True)
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

__all__ = ["PROBES", "minimise"]

PROBES = (-2.0, -1.0, -0.5, 0.5, 1.0, 2.0)     # probe lengths, in steps


def _vertex(a: Sequence[float], f: Sequence[float]) -> float | None:
    """The abscissa of the minimum of the parabola through three points
    whose middle one is the lowest; None if it is not strictly between the
    outer two (collinear points)."""
    (a0, a1, a2), (f0, f1, f2) = a, f
    den = (a1 - a0) * (f1 - f2) - (a1 - a2) * (f1 - f0)
    if den == 0.0:
        return None
    v = a1 - 0.5 * ((a1 - a0) ** 2 * (f1 - f2) - (a1 - a2) ** 2 * (f1 - f0)) / den
    return float(v) if np.isfinite(v) and a0 < v < a2 else None


def minimise(costs: Callable[[list], list], x0, budget: int, step: float = 1.0,
             xtol: float = 1e-2, ftol: float = 1e-4) -> tuple[np.ndarray, float, int]:
    """Minimise from x0 with at most ``budget`` points evaluated; ``costs``
    takes a list of points and returns their costs (one batch). Returns
    (best x, its cost, points evaluated)."""
    x = np.asarray(x0, float).copy()
    n = x.size
    fx = float(costs([x.copy()])[0])
    used = 1
    directions = np.eye(n)
    steps = np.full(n, float(step))
    while used < budget:
        x_sweep, f_sweep = x.copy(), fx
        drops = np.zeros(n)
        for i in range(n):
            left = budget - used
            if left <= 0:
                break
            d = directions[i]
            probes = np.asarray(PROBES[:left]) * steps[i]
            values = [float(v) for v in costs([x + a * d for a in probes])]
            used += len(probes)
            k = int(np.argmin(values))
            if values[k] >= fx:
                steps[i] *= 0.5
                continue
            line = sorted(zip(list(probes) + [0.0], values + [fx]))
            at = [p for p, _ in line].index(probes[k])
            best_a, best_f = float(probes[k]), values[k]
            if 0 < at < len(line) - 1 and used < budget:
                v = _vertex(*zip(*line[at - 1:at + 2]))
                if v is not None and v not in (p for p, _ in line):
                    fv = float(costs([x + v * d])[0])
                    used += 1
                    if fv < best_f:
                        best_a, best_f = v, fv
            drops[i] = fx - best_f
            x, fx = x + best_a * d, best_f
            if abs(best_a) >= abs(probes).max():
                steps[i] *= 2.0
        move = x - x_sweep
        if np.any(move) and drops.max() > 0.0:
            j = int(np.argmax(drops))
            directions[j] = move / np.linalg.norm(move)
            steps[j] = float(np.linalg.norm(move))
        if f_sweep - fx <= ftol * abs(f_sweep) and steps.max() < xtol:
            break
    return x, fx, used
