"""One pass of modified dynamic programming: the backward pass with links and
the forward trace (planner.md), shared by the time-domain MDP, the
phase-space MDP (per joint) and full dynamic programming.

Stages 0 .. N-1; stage j has ``counts[j]`` points, point 0 being the zeroth
(current) point; stage 0 has one point. A *choice* gives one point index
per stage; ``build(choice)`` makes its trajectory. The trajectory through
point p of stage j is made of the zeroth points of the stages before j, p,
a point k of stage j+1 and the continuation already linked from k:

- stage N-2: every point with every terminal point;
- stage j = N-3 .. 1: every point p with every point k of stage j+1 and k's
  link; the best k is p's link. The zeroth point's trajectories are those
  already evaluated for stage j+1 (the cache answers them);
- the best point of stage 1 is stage 0's link; reading the links forward
  gives the optimum.

All trajectories of one stage are independent: they go to
``evaluator.map`` together (in parallel when it has an executor). Ties go
to the lower index, so the zeroth point wins a tie and the result does not
depend on the order in which an executor returns.

>>> from types import SimpleNamespace
>>> class Bowl:                       # cost of a choice: distance from (2, 1, 0)
...     def map(self, trs): return [SimpleNamespace(cost=float(sum((a - b) ** 2
...                                 for a, b in zip(t, (0, 2, 1, 0))))) for t in trs]
>>> out = backward_pass([1, 3, 3, 1], lambda c: c, Bowl())
>>> out.choice, out.cost
((0, 2, 1, 0), 0.0)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

__all__ = ["PassOutcome", "backward_pass", "pass_trajectories"]


class BudgetExhausted(Exception):
    """The next stage's evaluations would exceed the evaluation budget."""


@dataclass(frozen=True)
class PassOutcome:
    choice: tuple[int, ...]     # the optimum: one point index per stage
    cost: float
    evaluation: object          # the optimum's Evaluation
    trajectories: int           # trajectories the pass asked for (before the cache)


def pass_trajectories(counts: Sequence[int]) -> int:
    """Trajectories one pass asks for: planner.md's Q^P ((N-3)(Q^P - 1) + M)
    for the time domain (counts = 1, Q^P, ..., Q^P, M).

    >>> pass_trajectories([1, 27, 27, 27, 9])
    1647
    """
    n = list(counts)
    N = len(n)
    if N < 2:
        return 0
    if N == 2:
        return n[1]
    total = n[N - 2] * n[N - 1]
    for j in range(1, N - 2):
        total += (n[j] - 1) * n[j + 1]
    return total


def backward_pass(counts: Sequence[int], build: Callable[[tuple[int, ...]], object],
                  evaluator, budget_check: Callable[[list], None] | None = None) -> PassOutcome:
    """One pass over the stages with ``counts`` points each (counts[0] == 1).

    :param build: choice -> trajectory.
    :param evaluator: has ``map(trajectories) -> [Evaluation]``.
    :param budget_check: called with a stage's trajectories before they are
        evaluated; raises :class:`BudgetExhausted` to stop the pass.
    """
    n = [int(c) for c in counts]
    N = len(n)
    if N < 2 or n[0] != 1 or min(n) < 1:
        raise ValueError(f"a pass needs stage 0 with one point and N >= 2 stages, got {n}")
    link: list[np.ndarray | None] = [None] * N
    best: list[np.ndarray | None] = [None] * N
    evals: list[list | None] = [None] * N
    asked = 0

    def continuation(j: int, k: int) -> tuple[int, ...]:
        out = [k]
        while j < N - 1:
            k = int(link[j][k])
            j += 1
            out.append(k)
        return tuple(out)

    for j in range(N - 2, -1, -1):
        if j == 0 and N > 2:
            # stage 0's only trajectories are stage 1's, already evaluated
            link[0] = np.array([int(np.argmin(best[1]))])
            best[0] = np.array([best[1][link[0][0]]])
            evals[0] = [evals[1][link[0][0]]]
            break
        choices = [(0,) * j + (p,) + continuation(j + 1, k)
                   for p in range(n[j]) for k in range(n[j + 1])]
        if j == N - 2:
            asked += len(choices)
        else:
            asked += (n[j] - 1) * n[j + 1]
        trajectories = [build(c) for c in choices]
        if budget_check is not None:
            budget_check(trajectories)
        results = evaluator.map(trajectories)
        cost = np.array([r.cost for r in results], float).reshape(n[j], n[j + 1])
        link[j] = np.argmin(cost, axis=1)          # first minimum: lower index wins ties
        best[j] = cost[np.arange(n[j]), link[j]]
        evals[j] = [results[p * n[j + 1] + int(link[j][p])] for p in range(n[j])]
    choice = (0,) + continuation(1, int(link[0][0]))
    return PassOutcome(choice, float(best[0][0]), evals[0][0], asked)
