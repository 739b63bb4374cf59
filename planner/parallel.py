"""Executors for the independent evaluations of an MDP stage (and for the
random-start study's independent runs).

Three kinds, all ``concurrent.futures.Executor``:

- ``"local"`` (default): a process pool on this machine (spawn context, all
  cores unless told otherwise); every worker builds the problem and its
  energy model (the plant FMU) once, in its initializer, not per task;
- ``"dask"``: a Dask distributed cluster, ``Client(address).get_executor()``;
  each worker builds the problem once, on first use;
- ``"serial"``: in this process, one task after the other (for comparison).

Tasks carry the problem as its file text (:class:`ProblemSpec`), not as an
object: workers parse it themselves, so nothing unpicklable (a loaded FMU)
crosses a process boundary. Trajectories go in chunks to keep the overhead
per task small against a 1 ms evaluation. The evaluations are pure
functions of the trajectory, so results do not depend on the executor.

>>> with open_executor("serial") as ex:
...     list(ex.map(abs, [-1, 2]))
[1, 2]
"""

from __future__ import annotations

import atexit
import hashlib
import math
import os
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property, partial
from multiprocessing import get_context

from planner.names import EXECUTORS
from planner.problem import parse_problem
from v15base import log
from v15base.child_process import die_with_parent
from v15base.errors import UserError
from v15base.toml_fields import is_whole

__all__ = [
    "EXECUTORS",
    "ExecutorError",
    "ProblemSpec",
    "SerialExecutor",
    "evaluate_all",
    "executor_workers",
    "open_executor",
    "problem_spec",
    "worker_problem",
]

_log = log.logger("planner")

CHUNKS_PER_WORKER = 4


class ExecutorError(UserError, RuntimeError):
    """An executor could not be started or reached; the message says which."""


@dataclass(frozen=True)
class ProblemSpec:
    """A problem as its file text: what a worker needs to build it."""

    text: str
    source: str
    model_robot: str | None = None     # Problem.with_robot's, applied after parsing

    @cached_property
    def key(self) -> str:
        return hashlib.sha256((self.source + "\0" + self.text + "\0"
                               + (self.model_robot or "")).encode()).hexdigest()


def problem_spec(problem):
    """The ProblemSpec of a file-based problem; any other problem object is
    sent as it is (it must pickle)."""
    text = getattr(problem, "text", None)
    if isinstance(text, str) and text:
        return ProblemSpec(text, problem.source, getattr(problem, "model_robot", None))
    return problem


_WORKER_PROBLEMS: dict = {}


def _close_worker_problems() -> None:
    for p in _WORKER_PROBLEMS.values():
        p.close()
    _WORKER_PROBLEMS.clear()


atexit.register(_close_worker_problems)


def worker_problem(spec):
    """The problem of a spec in this process, built (with its energy model)
    on first use and kept."""
    if not isinstance(spec, ProblemSpec):
        return spec
    p = _WORKER_PROBLEMS.get(spec.key)
    if p is None:
        p = parse_problem(spec.text, spec.source)
        if spec.model_robot and spec.model_robot != p.model_robot:
            p = p.with_robot(spec.model_robot)
        p.energy_model()
        _WORKER_PROBLEMS[spec.key] = p
    return p


def init_worker(spec=None, parent: int | None = None) -> None:
    """Process-pool initializer: die with the planner (a `v15 plan` killed
    leaves no worker computing on; ``parent``, the planner's pid, named
    by the planner: one killed while this worker was still importing is
    not mistaken for the process that adopted it), and build the problem
    once per worker."""
    die_with_parent(parent)
    log.configure("planner-worker")
    if spec is not None:
        worker_problem(spec)


def evaluate_chunk(spec, trajectories) -> list:
    problem = worker_problem(spec)
    return [problem.evaluate(t) for t in trajectories]


class SerialExecutor(Executor):
    """Runs every task at once in the calling process."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
            f.set_exception(exc)
        return f


def executor_workers(executor) -> int:
    """How many tasks the executor runs at once (best guess)."""
    if isinstance(executor, SerialExecutor):
        return 1
    n = getattr(executor, "_max_workers", None)
    if n:
        return int(n)
    client = getattr(executor, "_client", None)
    if client is not None:
        try:
            return max(1, sum(client.nthreads().values()))
        except Exception as exc:  # noqa: BLE001 - a guess only: a scheduler gone, a client closed
            _log.debug("workers of %r unknown (%s: %s); guessing the cores", client,
                       type(exc).__name__, exc)
    return os.cpu_count() or 1


def evaluate_all(executor, problem, trajectories) -> list:
    """The problem's Evaluations of the trajectories, in order, through the
    executor (threads share the problem; processes get its spec)."""
    trajectories = list(trajectories)
    if isinstance(executor, ThreadPoolExecutor):
        return list(executor.map(problem.evaluate, trajectories))
    spec = problem_spec(problem)
    if isinstance(executor, SerialExecutor):
        return evaluate_chunk(spec, trajectories)
    n_chunks = CHUNKS_PER_WORKER * executor_workers(executor)
    size = max(1, math.ceil(len(trajectories) / n_chunks))
    chunks = [trajectories[i:i + size] for i in range(0, len(trajectories), size)]
    out: list = []
    for part in executor.map(partial(evaluate_chunk, spec), chunks):
        out.extend(part)
    return out


def _check_workers(workers) -> int:
    if workers is None:
        return os.cpu_count() or 1
    if not is_whole(workers, 1):
        raise ExecutorError(f"--workers must be a whole number of at least 1, got {workers!r}")
    return workers


@contextmanager
def open_executor(kind: str = "local", workers: int | None = None,
                  scheduler: str | None = None, problem=None, timeout: float = 10.0):
    """An executor of the given kind, closed (workers stopped) on exit.

    :param workers: local pool size (default: all cores).
    :param scheduler: the Dask scheduler address (``tcp://host:port``).
    :param problem: built once in every worker ahead of the first task.
    :param timeout: seconds to wait for the Dask scheduler.
    """
    if kind not in EXECUTORS:
        raise ExecutorError(f"executor {kind!r} is not one of {', '.join(EXECUTORS)}")
    spec = None if problem is None else problem_spec(problem)
    if kind == "serial":
        _check_workers(workers)
        yield SerialExecutor()
        return
    if kind == "local":
        n = _check_workers(workers)
        pool = ProcessPoolExecutor(n, mp_context=get_context("spawn"), initializer=init_worker,
                                   initargs=(spec, os.getpid()))
        try:
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return
    if not scheduler:
        raise ExecutorError("--executor dask needs --scheduler ADDRESS (tcp://host:port)")
    try:   # optional dependency: the dask extra
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - a dependency of the project
        raise ExecutorError(f"--executor dask needs the 'distributed' package ({exc})") from None
    try:
        client = Client(scheduler, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ExecutorError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from None
    try:
        if spec is not None:
            client.run(init_worker, spec)
        yield client.get_executor()
    finally:
        client.close()
