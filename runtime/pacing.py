"""Soft-real-time periodic tasks: absolute monotonic deadlines, overruns
counted as missed cycles with skip-ahead (never a burst of late cycles), and
per-task jitter statistics.

A :class:`Task` is a name, a period and a phase (whole milliseconds from the
run's epoch) and a function called with the tick's time (ms). The same tasks
run under the real-time :class:`RealtimeScheduler` (this module) or the
lockstep clock (:mod:`runtime.lockstep_clock`).

Tick k of a task is due at ``epoch + (phase + k * period) / 1000`` on the
monotonic clock. The scheduler wakes at the deadline and records the
lateness (jitter). If one or more later deadlines have already passed when
the task could start (an overrun of the previous tick, or a late wake-up),
it skips ahead to the most recent one and counts the skipped ticks as
missed: the task runs once, late, and then keeps its grid.

>>> s = JitterStats()
>>> for x in (0.0001, 0.0002, 0.0003, 0.004):
...     s.record(x)
>>> s.summary()["max_ms"], s.summary()["p50_ms"]     # p50: the upper edge of its 10 us bin
(4.0, 0.21)
"""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from v15base import log

__all__ = ["DEFAULT_RT_PRIORITY", "JitterStats", "RealtimeScheduler", "Task", "fifo_permitted",
           "scheduling", "set_priority"]

_log = log.logger("runtime")

_BIN_S = 10e-6          # histogram resolution of the jitter percentiles
# real time: the SCHED_FIFO priority a run uses where it may (a loaded 2-core
# machine latched the watchdog within 100 ms at normal priority, not at 20)
DEFAULT_RT_PRIORITY = 20
_BINS = 10_000          # 0 .. 100 ms; later goes to the last bin (max kept exactly)


class JitterStats:
    """Lateness of the task starts against their deadlines: a histogram of
    10 us bins (percentiles within 10 us) and the exact maximum."""

    def __init__(self) -> None:
        self._hist = [0] * (_BINS + 1)
        self.count = 0
        self.max_s = 0.0
        self.sum_s = 0.0

    def record(self, lateness_s: float) -> None:
        x = lateness_s if lateness_s > 0.0 else 0.0
        i = int(x / _BIN_S)
        self._hist[i if i < _BINS else _BINS] += 1
        self.count += 1
        self.sum_s += x
        if x > self.max_s:
            self.max_s = x

    def percentile_s(self, p: float) -> float:
        """Upper edge of the bin holding the p-th percentile (0 if empty)."""
        if not self.count:
            return 0.0
        rank = math.ceil(p / 100.0 * self.count)
        seen = 0
        for i, n in enumerate(self._hist):
            seen += n
            if seen >= rank and n:
                return min((i + 1) * _BIN_S, self.max_s) if i < _BINS else self.max_s
        return self.max_s

    def summary(self) -> dict:
        return {"p50_ms": round(self.percentile_s(50) * 1e3, 3),
                "p99_ms": round(self.percentile_s(99) * 1e3, 3),
                "max_ms": round(self.max_s * 1e3, 3)}


@dataclass
class Task:
    """A periodic task: ``fn(t_ms)`` every ``period_ms`` from ``phase_ms``."""

    name: str
    period_ms: int
    fn: Callable[[int], object]
    phase_ms: int = 0
    cycles: int = 0
    missed: int = 0
    overruns: int = 0          # ticks that ended after the next deadline
    errors: int = 0
    jitter: JitterStats = field(default_factory=JitterStats)
    busy_s: float = 0.0        # time spent inside fn
    last_error: str = ""

    def __post_init__(self) -> None:
        if isinstance(self.period_ms, bool) or not isinstance(self.period_ms, int) \
                or self.period_ms < 1:
            raise ValueError(f"task {self.name}: period {self.period_ms!r} ms must be a whole "
                             "number >= 1")
        self.phase_ms = int(self.phase_ms) % self.period_ms

    def due(self, t_ms: int) -> bool:
        """True if a tick of this task falls on virtual time ``t_ms``."""
        return t_ms >= self.phase_ms and (t_ms - self.phase_ms) % self.period_ms == 0

    def next_after(self, t_ms: int) -> int:
        """The first tick time strictly after ``t_ms``."""
        if t_ms < self.phase_ms:
            return self.phase_ms
        k = (t_ms - self.phase_ms) // self.period_ms + 1
        return self.phase_ms + k * self.period_ms

    def run(self, t_ms: int) -> None:
        """One tick; an exception is counted and kept, not raised (a periodic
        task must keep its period)."""
        t0 = time.perf_counter()
        try:
            self.fn(t_ms)
        except Exception as exc:  # noqa: BLE001 - reported through stats / events
            self.errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            if self.errors == 1:      # the first with its traceback, the rest counted
                _log.exception("task %s failed at t = %d ms", self.name, t_ms)
        finally:
            self.busy_s += time.perf_counter() - t0
            self.cycles += 1

    def stats(self) -> dict:
        d = {"period_ms": self.period_ms, "cycles": self.cycles, "missed": self.missed,
             "overruns": self.overruns, "errors": self.errors,
             "busy_ms_mean": round(self.busy_s / self.cycles * 1e3, 4) if self.cycles else 0.0}
        d.update(self.jitter.summary())
        if self.last_error:
            d["last_error"] = self.last_error
        return d


class _Slot:
    __slots__ = ("task", "k")

    def __init__(self, task: Task, k: int) -> None:
        self.task = task
        self.k = k


class RealtimeScheduler:
    """Runs tasks on absolute monotonic deadlines in the calling thread
    (earliest deadline first; tasks of one process share one thread, so they
    never preempt each other).

    :param epoch: monotonic time (s) of t = 0 (shared by all processes of a
        run on one host).
    """

    def __init__(self, epoch: float) -> None:
        self.epoch = float(epoch)
        self._slots: dict[str, _Slot] = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.finished: dict[str, Task] = {}

    # ---- the task set (any thread) ----

    def add(self, task: Task) -> None:
        """Start ``task`` at its next deadline from now."""
        now_ms = (time.monotonic() - self.epoch) * 1000.0
        k = max(0, math.ceil((now_ms - task.phase_ms) / task.period_ms))
        with self._lock:
            if task.name in self._slots:
                raise ValueError(f"task {task.name} already scheduled")
            self._slots[task.name] = _Slot(task, k)
        self._wake.set()

    def remove(self, name: str) -> Task | None:
        with self._lock:
            slot = self._slots.pop(name, None)
        if slot is not None:
            self.finished[name] = slot.task
        self._wake.set()
        return None if slot is None else slot.task

    def tasks(self) -> list[Task]:
        with self._lock:
            return [s.task for s in self._slots.values()]

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    # ---- the loop ----

    def _deadline(self, slot: _Slot) -> float:
        t = slot.task
        return self.epoch + (t.phase_ms + slot.k * t.period_ms) / 1000.0

    def run(self) -> None:
        """Run until :meth:`stop`."""
        while not self._stop.is_set():
            with self._lock:
                slots = list(self._slots.values())
            if not slots:
                self._wake.wait(0.1)
                self._wake.clear()
                continue
            slot = min(slots, key=self._deadline)
            deadline = self._deadline(slot)
            if not self._sleep_until(deadline):
                continue  # woken: the task set changed, or stop
            task = slot.task
            if task.name not in self._slots:
                continue
            now = time.monotonic()
            period_s = task.period_ms / 1000.0
            # skip ahead to the latest deadline that has passed
            late_k = int((now - deadline) // period_s)
            if late_k > 0:
                task.missed += late_k
                slot.k += late_k
                deadline = self._deadline(slot)
            task.jitter.record(now - deadline)
            task.run(task.phase_ms + slot.k * task.period_ms)
            slot.k += 1
            if time.monotonic() > self._deadline(slot):
                task.overruns += 1

    def _sleep_until(self, deadline: float) -> bool:
        """Sleep to the deadline; False if woken early by a change or stop."""
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return True
            if remaining > 0.002:
                # coarse wait that a task-set change can interrupt
                if self._wake.wait(remaining - 0.001):
                    self._wake.clear()
                    return False
            else:
                time.sleep(remaining)


def _threads() -> list[int]:
    """The thread ids of this process (Linux; just the process elsewhere)."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def fifo_permitted() -> bool:
    """This process may put its threads under SCHED_FIFO (root, the
    CAP_SYS_NICE capability or an RLIMIT_RTPRIO): tried on the calling thread
    at priority 1 and put back at once."""
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, policy, param)
    except (OSError, AttributeError):
        return False
    return True


def scheduling(rt_priority: int) -> str:
    """The scheduler of a real-time run at ``rt_priority`` in words."""
    return f"SCHED_FIFO priority {rt_priority}" if rt_priority else "normal priority"


def set_priority(nice: int = 0, rt_priority: int = 0) -> str | None:
    """Change every thread of this process by ``nice`` and, with
    ``rt_priority``, put it under SCHED_FIFO at that priority (Linux keeps
    priorities per thread). Both need the privilege: returns what could not
    be done, or None."""
    if not nice and not rt_priority:
        return None
    try:
        for tid in _threads():
            try:
                if nice:
                    os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + nice)
                if rt_priority:
                    os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(rt_priority))
            except ProcessLookupError:
                continue            # a thread that ended meanwhile
    except (OSError, AttributeError) as exc:
        what = f"niceness {nice:+d}" if nice else ""
        what += (" and " if nice and rt_priority else "") + (
            f"SCHED_FIFO priority {rt_priority}" if rt_priority else "")
        return f"cannot use {what} ({exc})"
    return None
