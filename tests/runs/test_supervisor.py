"""station/supervisor.py: a child's environment is set before it imports
numpy (OpenBLAS starts no worker thread in it), and a stop in stages stops
the children of a stage together and the next stage after them."""

from __future__ import annotations

import multiprocessing as mp
import os

from station.supervisor import CHILD_ENVIRONMENT, ChildEnvironment, Supervisor


# what a child runs (through exec: a spawned child imports no test module)
REPORT = """
import os, sys
before = "numpy" in sys.modules
import numpy    # its import starts OpenBLAS
conn.send({"numpy_before": before, "env": {k: os.environ.get(k) for k in names},
           "threads": len(os.listdir("/proc/self/task"))})
conn.close()
"""

STOPPING = """
import os, signal, time
def on_term(signum, frame):     # 0.3 s to stop after SIGTERM
    times.put((name, "term", time.monotonic()))
    time.sleep(0.3)
    times.put((name, "exit", time.monotonic()))
    times.close()
    times.join_thread()     # the queue's thread has written all of it
    os._exit(0)
signal.signal(signal.SIGTERM, on_term)
times.put((name, "up", time.monotonic()))
while True:
    time.sleep(0.05)
"""


def test_a_child_has_its_environment_before_numpy_loads(monkeypatch):
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("V15_TEST_MINE", "the user's")      # a setting of the user stays
    env = dict(CHILD_ENVIRONMENT, V15_TEST_MINE="the supervisor's", V15_TEST_NEW="set")
    ctx = mp.get_context("spawn")
    receive, send = ctx.Pipe(duplex=False)
    p = ctx.Process(target=exec, args=(REPORT, {"environment": ChildEnvironment(env),
                                                "names": sorted(env), "conn": send}))
    p.start()
    send.close()
    got = receive.recv()
    p.join(10)
    assert p.exitcode == 0
    assert got["numpy_before"] is False
    assert got["env"] == {"OPENBLAS_NUM_THREADS": "1", "V15_TEST_MINE": "the user's",
                          "V15_TEST_NEW": "set"}
    assert got["threads"] == 1          # no OpenBLAS worker thread next to the main one
    assert "V15_TEST_NEW" not in os.environ      # this process's environment is untouched


def test_a_stage_stops_together_and_the_next_after_it(config):
    ctx = mp.get_context("spawn")
    times = ctx.Queue()
    sup = Supervisor(config(mode="lockstep", duration_s=1.0))
    try:
        for name in ("cpu1", "cpu0", "cpu2", "hardware"):
            sup.procs[name] = ctx.Process(target=exec, args=(STOPPING, {"name": name,
                                                                         "times": times}))
            sup.procs[name].start()
        assert sorted(times.get(timeout=60)[0] for _ in range(4)) == [
            "cpu0", "cpu1", "cpu2", "hardware"]
        codes = sup.stop((("cpu1", "cpu0", "cpu2"), "hardware"))
    finally:
        sup.close()
    assert codes == {"cpu1": 0, "cpu0": 0, "cpu2": 0, "hardware": 0}
    got = {}
    for _ in range(8):
        name, what, t = times.get(timeout=10)
        got[name, what] = t
    cpus = ("cpu1", "cpu0", "cpu2")
    # every CPU had its SIGTERM before any of them had exited: together
    assert max(got[c, "term"] for c in cpus) < min(got[c, "exit"] for c in cpus)
    # the hardware's came after all of them had exited
    assert got["hardware", "term"] > max(got[c, "exit"] for c in cpus)
