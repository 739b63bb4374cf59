"""The lockstep protocol on real Zenoh sessions (three nodes in this
process): the clock stops at every time a task is due and nowhere else, and
a task at tick t sees exactly the messages sent in the ticks before t -
whatever the network does."""

from __future__ import annotations

import threading

import pytest

from runtime.lockstep_clock import ClockMaster, SeqTracker
from runtime.node import Node
from runtime.pacing import Task
from runtime.run_config import Ports, RunConfig
from runtime.zenoh_layout import Layout

from .conftest import wait_until


def test_seq_tracker_waits_for_announced_counts():
    lay = Layout("v15")
    tr = SeqTracker(lay)
    tr.consume("v15/cpu1/setpoint")
    assert tr.wait({"v15/cpu1/setpoint": 0}, 0.0) == {}
    assert tr.wait({"v15/cpu1/setpoint": 2}, 0.01) == {"v15/cpu1/setpoint": (0, 2)}
    threading.Timer(0.05, lambda: (tr.note("v15/cpu1/setpoint", 1),
                                   tr.note("v15/cpu1/setpoint", 2))).start()
    assert tr.wait({"v15/cpu1/setpoint": 2}, 5.0) == {}
    tr.consume("v15/cpu0/hand/data")
    tr.forget("cpu0")                       # a dead publisher is not waited for
    assert tr.wait({"v15/cpu0/hand/data": 7}, 0.01) == {}


@pytest.fixture
def nodes():
    cfg = RunConfig(ports=Ports.free(), mode="lockstep", duration_s=0.2)
    made = [Node(n, cfg) for n in ("hardware", "cpu0", "cpu1")]
    yield made
    for n in made:
        n.stop()
        n.close()


def test_ticks_at_due_times_and_inputs_from_earlier_ticks_only(nodes):
    hw, a, b = nodes
    lay = hw.layout
    advanced, stopped_at = [], []
    master = ClockMaster(hw.session, lay, advance=advanced.append, on_time=stopped_at.append,
                         next_own=lambda t: t + 1000, own_counts=dict, event=lambda *a, **k: None,
                         duration_ms=100)
    out = a.counted(lay.device_data("x"))
    a_ticks, seen_at = [], {}
    received = []
    b.subscribe(lay.device_data("x"), lambda m: received.append(m["t_ms"]), consumed=True)

    def a_tick(t):
        a_ticks.append(t)
        out.put({"t_ms": t})

    def b_tick(t):
        seen_at[t] = list(received)

    for node, tasks in ((a, [Task("a", 10, a_tick), Task("a25", 25, lambda t: None)]),
                        (b, [Task("b", 10, b_tick)])):
        node.executor = node.make_executor()
        for task in tasks:
            node.add_task(task)
    runners = [threading.Thread(target=n.executor.run, daemon=True) for n in (a, b)]
    for r in runners:
        r.start()
    stop = threading.Event()
    master.run(stop)
    master.close()
    # the clock stopped at the union of the task grids and advanced in between
    due = sorted(set(range(0, 100, 10)) | set(range(0, 100, 25)))
    assert stopped_at == due + [100]
    assert advanced == [y - x for x, y in zip(due, due[1:] + [100])]
    assert master.ticks == len(due)
    # b at tick t saw exactly a's messages of the ticks before t
    assert a_ticks == list(range(0, 100, 10))
    for t, seen in seen_at.items():
        assert seen == [x for x in a_ticks if x < t]
    assert sorted(seen_at) == list(range(0, 100, 10))


def test_a_process_is_woken_only_by_its_own_ticks(nodes):
    """Each process gets the ticks at which it has a task due, on its own key;
    the recorder's counts come on clock/tick at most once per mark_ms."""
    from runtime.lockstep_clock import tick_key
    from runtime.zenoh_layout import decode

    hw, a, b = nodes
    lay = hw.layout
    master = ClockMaster(hw.session, lay, advance=lambda n: None, on_time=lambda t: None,
                         next_own=lambda t: t + 1000, own_counts=dict, event=lambda *a, **k: None,
                         duration_ms=100, mark_ms=50)
    got = {"cpu0": [], "cpu1": [], "marks": []}
    finals = {"cpu0": [], "cpu1": []}      # each process's last message: its last inbox

    def on_tick(s, p):
        m = decode(s.payload)
        (finals[p] if m.get("finished") else got[p]).append(m["t_ms"])

    subs = [hw.session.declare_subscriber(tick_key(lay, p), lambda s, p=p: on_tick(s, p))
            for p in ("cpu0", "cpu1")]
    subs.append(hw.session.declare_subscriber(lay.tick, lambda s: got["marks"].append(
        decode(s.payload)["t_ms"])))
    ran = {"a": [], "b": []}
    for node, task in ((a, Task("a", 10, ran["a"].append)),
                       (b, Task("b", 25, ran["b"].append, phase_ms=5))):
        node.executor = node.make_executor()
        node.add_task(task)
    runners = [threading.Thread(target=n.executor.run, daemon=True) for n in (a, b)]
    for r in runners:
        r.start()
    master.run(threading.Event())
    master.close()
    # the observer's own subscription may get the last ticks a little later
    wait_until(lambda: len(got["cpu0"]) >= 10 and len(got["cpu1"]) >= 4
               and finals["cpu0"] and finals["cpu1"], 10.0, "the ticks")
    for s in subs:
        s.undeclare()
    assert ran["a"] == list(range(0, 100, 10)) and ran["b"] == [5, 30, 55, 80]
    assert got["cpu0"] == ran["a"] and got["cpu1"] == ran["b"]
    assert finals == {"cpu0": [100], "cpu1": [100]}
    assert got["marks"] == [0, 50]
