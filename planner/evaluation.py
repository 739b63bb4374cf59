"""The one evaluation counter and the cache of identical trajectories, shared
by every optimiser.

``Evaluator.evaluate(trajectory)`` returns the problem's
:class:`~planner.problem.Evaluation`; a trajectory met before (same
representation, knots, values, slopes and time, bit for bit) is answered
from the cache and not counted again. ``evaluations`` counts the energy-model
runs exactly, line-search evaluations included; ``calls`` counts every
request. ``map`` evaluates several trajectories, through an
``concurrent.futures.Executor`` when one is given (the parallel stages of
the MDP; :mod:`planner.parallel` sends the trajectories to worker processes
that build the problem once); results come back in order and are counted
the same way.

>>> from planner.problem import load_problem
>>> ev = Evaluator(load_problem("single-link-min-energy"))
>>> traj = ev.problem.initial_time_domain()
>>> a = ev.evaluate(traj); b = ev.evaluate(traj)
>>> ev.evaluations, ev.calls, ev.cache_hits
(1, 2, 1)
"""

from __future__ import annotations

import time
from collections import OrderedDict
from typing import Callable, Iterable

from planner.parallel import evaluate_all

__all__ = ["Evaluator"]


class Evaluator:
    """Counted, cached evaluation of trajectories for one problem.

    :param problem: the :class:`~planner.problem.Problem`.
    :param cache_size: trajectories kept (least recently used dropped).
    :param executor: optional Executor for :meth:`map`.
    :param on_evaluation: called with the evaluator after every model run.
    """

    def __init__(self, problem, cache_size: int = 4096, executor=None,
                 on_evaluation: Callable[["Evaluator"], None] | None = None) -> None:
        self.problem = problem
        self.cache_size = int(cache_size)
        self.executor = executor
        self.on_evaluation = on_evaluation
        self._cache: OrderedDict[bytes, object] = OrderedDict()
        self.evaluations = 0
        self.calls = 0
        self.cache_hits = 0
        self.best = None            # (Evaluation, trajectory) of the lowest cost seen
        self.started = time.perf_counter()

    @property
    def wall_s(self) -> float:
        return time.perf_counter() - self.started

    def _lookup(self, key: bytes):
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            self.cache_hits += 1
        return hit

    def _store(self, key: bytes, trajectory, evaluation) -> None:
        self.evaluations += 1
        self._cache[key] = evaluation
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        if self.best is None or evaluation.cost < self.best[0].cost:
            self.best = (evaluation, trajectory)
        if self.on_evaluation is not None:
            self.on_evaluation(self)

    def evaluate(self, trajectory):
        """The problem's Evaluation of one trajectory (cached)."""
        self.calls += 1
        key = trajectory.key()
        hit = self._lookup(key)
        if hit is not None:
            return hit
        evaluation = self.problem.evaluate(trajectory)
        self._store(key, trajectory, evaluation)
        return evaluation

    def cost(self, trajectory) -> float:
        return self.evaluate(trajectory).cost

    def pending(self, trajectories: Iterable) -> int:
        """How many model runs evaluating these trajectories would take (the
        distinct ones not in the cache); counts nothing."""
        keys = {tr.key() for tr in trajectories}
        return sum(1 for k in keys if k not in self._cache)

    def map(self, trajectories: Iterable) -> list:
        """Evaluate several trajectories (in parallel through the executor,
        if any); cached ones are not recomputed."""
        trajectories = list(trajectories)
        out: list = [None] * len(trajectories)
        todo: dict[bytes, list[int]] = {}
        for i, tr in enumerate(trajectories):
            self.calls += 1
            key = tr.key()
            hit = self._lookup(key)
            if hit is not None:
                out[i] = hit
            elif key in todo:
                self.cache_hits += 1
                todo[key].append(i)
            else:
                todo[key] = [i]
        keys = list(todo)
        first = [trajectories[todo[k][0]] for k in keys]
        if self.executor is not None and len(first) > 1:
            results = evaluate_all(self.executor, self.problem, first)
        else:
            results = [self.problem.evaluate(tr) for tr in first]
        for key, tr, ev in zip(keys, first, results):
            self._store(key, tr, ev)
            for i in todo[key]:
                out[i] = ev
        return out
