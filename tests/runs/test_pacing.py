"""Real-time pacing: absolute deadlines, overruns counted as missed cycles
with skip-ahead (no burst), jitter percentiles."""

from __future__ import annotations

import os
import threading
import time

import pytest

from runtime.pacing import JitterStats, RealtimeScheduler, Task, set_priority


def test_jitter_percentiles_from_the_histogram():
    s = JitterStats()
    for k in range(1, 101):                  # 0.1 .. 10 ms
        s.record(k * 1e-4)
    assert s.count == 100
    assert s.percentile_s(50) == pytest.approx(5.0e-3, abs=1e-5)
    assert s.percentile_s(99) == pytest.approx(9.9e-3, abs=1e-5)
    assert s.summary()["max_ms"] == 10.0
    s.record(0.5)                            # beyond the histogram: max kept exactly
    assert s.summary()["max_ms"] == 500.0
    assert JitterStats().summary() == {"p50_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0}


def test_task_grid():
    t = Task("x", 10, lambda t: None, phase_ms=5)
    assert [k for k in range(0, 40) if t.due(k)] == [5, 15, 25, 35]
    assert t.next_after(0) == 5 and t.next_after(5) == 15 and t.next_after(14) == 15
    with pytest.raises(ValueError):
        Task("bad", 0, lambda t: None)


def _run_for(sched: RealtimeScheduler, seconds: float) -> None:
    th = threading.Thread(target=sched.run, daemon=True)
    th.start()
    time.sleep(seconds)
    sched.stop()
    th.join(5)
    assert not th.is_alive()


def test_a_task_keeps_its_absolute_grid():
    seen = []
    sched = RealtimeScheduler(time.monotonic() + 0.05)
    task = Task("tick", 10, seen.append, phase_ms=3)
    sched.add(task)
    _run_for(sched, 0.55)
    # ticks at 3, 13, 23, ... ms; none lost on a machine that is not overloaded
    assert all(t % 10 == 3 for t in seen)
    assert len(seen) + task.missed >= 45
    assert task.missed <= 5
    assert task.cycles == len(seen)


def test_an_overrunning_task_skips_ahead_instead_of_bursting():
    starts = []

    def slow(t_ms):
        starts.append((t_ms, time.monotonic()))
        time.sleep(0.025)                    # 2.5 periods

    sched = RealtimeScheduler(time.monotonic())
    task = Task("slow", 10, slow)
    sched.add(task)
    _run_for(sched, 0.6)
    # every start is late by less than a period: the missed deadlines were skipped
    assert task.cycles <= 0.6 / 0.025 + 2
    assert task.missed >= task.cycles        # two deadlines pass in each 25 ms tick
    assert task.overruns >= task.cycles - 1
    gaps = [b[0] - a[0] for a, b in zip(starts, starts[1:])]
    assert all(g >= 20 for g in gaps)        # never two ticks back to back
    assert all(t % 10 == 0 for t, _ in starts)


def test_tasks_can_be_added_and_removed_while_running():
    a, b = [], []
    sched = RealtimeScheduler(time.monotonic())
    sched.add(Task("a", 5, a.append))
    th = threading.Thread(target=sched.run, daemon=True)
    th.start()
    time.sleep(0.1)
    sched.add(Task("b", 7, b.append))
    time.sleep(0.1)
    removed = sched.remove("a")
    n = len(a)
    time.sleep(0.1)
    sched.stop()
    th.join(5)
    assert removed.name == "a" and len(a) == n and n >= 30
    assert len(b) >= 20 and all(t % 7 == 0 for t in b)
    assert "a" in sched.finished


def test_an_exception_is_counted_not_raised():
    def bad(t):
        raise RuntimeError("boom")

    sched = RealtimeScheduler(time.monotonic())
    task = Task("bad", 10, bad)
    sched.add(task)
    _run_for(sched, 0.1)
    assert task.errors >= 5 and "boom" in task.last_error


_NICENESS_CHILD = """
import json, os, threading
from runtime.pacing import set_priority
ready, done = threading.Event(), threading.Event()
threading.Thread(target=lambda: (ready.set(), done.wait()), daemon=True).start()
ready.wait()
tids = [int(x) for x in os.listdir("/proc/self/task")]
before = [os.getpriority(os.PRIO_PROCESS, t) for t in tids]
failed = set_priority(nice=2)
after = [os.getpriority(os.PRIO_PROCESS, t) for t in tids]
done.set()
print(json.dumps([before, after, failed]))
"""


def test_set_priority_changes_every_thread_of_the_process():
    import json
    import subprocess
    import sys
    from pathlib import Path

    if not sys.platform.startswith("linux"):
        pytest.skip("per-thread priorities are Linux's")
    assert set_priority() is None                      # nothing asked, nothing done
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", _NICENESS_CHILD], cwd=root, capture_output=True,
                         text=True, timeout=60, check=True)
    before, after, failed = json.loads(out.stdout)
    assert failed is None
    assert len(before) >= 2                            # the main thread and the second one
    assert after == [min(n + 2, 19) for n in before]


def test_real_time_runs_use_sched_fifo_where_the_machine_permits_it():
    from runtime.pacing import DEFAULT_RT_PRIORITY, fifo_permitted, scheduling
    from runtime.run_config import Ports, RunConfig

    p = Ports.free()
    auto = RunConfig(ports=p, mode="realtime").rt_priority
    assert auto == (DEFAULT_RT_PRIORITY if fifo_permitted() else 0)
    assert RunConfig(ports=p, mode="lockstep").rt_priority == 0     # no deadlines to keep
    assert RunConfig(ports=p, mode="realtime", rt_priority=0).rt_priority == 0
    assert RunConfig(ports=p, mode="realtime", rt_priority=7).rt_priority == 7
    # the probe leaves the calling thread as it was
    before = os.sched_getscheduler(0)
    fifo_permitted()
    assert os.sched_getscheduler(0) == before
    assert scheduling(20) == "SCHED_FIFO priority 20" and scheduling(0) == "normal priority"
