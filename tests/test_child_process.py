"""die_with_parent: a child stops when its parent process dies, and only then.

Linux sends the parent-death signal when the *thread* that started a child
ends (prctl(2)). A supervisor started from a worker thread (the operator
page's) must keep its children until its own ordered stop: the end of that
thread alone must not stop them. The parent here is a real process that
starts the child from a thread which then ends, and later dies itself."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

CHILD = textwrap.dedent("""
    import signal, sys, time
    from v15base.child_process import die_with_parent
    marks = open(sys.argv[1], "a", buffering=1)
    signal.signal(signal.SIGTERM, lambda s, f: (marks.write("sigterm\\n"), sys.exit(0)))
    die_with_parent()
    marks.write("ready\\n")
    while True:
        time.sleep(0.05)
""")

PARENT = textwrap.dedent("""
    import subprocess, sys, threading, time
    marks, child = sys.argv[1], sys.argv[2]
    started = []
    def spawn():
        started.append(subprocess.Popen([sys.executable, "-c", child, marks]))
        deadline = time.monotonic() + 30
        while "ready" not in open(marks).read().split():   # its death signal is set
            if started[0].poll() is not None or time.monotonic() > deadline:
                return       # the test says what went wrong
            time.sleep(0.02)
    open(marks, "a").close()
    t = threading.Thread(target=spawn)
    t.start()
    t.join()                      # the thread that started the child has ended
    print(started[0].pid, flush=True)
    sys.stdin.readline()          # alive until told to die
""")


def _wait_for(path: Path, text: str, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text().split():
            return True
        time.sleep(0.02)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_the_child_outlives_the_spawning_thread_and_not_its_parent(tmp_path):
    marks = tmp_path / "marks.txt"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(marks), CHILD], env=env,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    child_pid = None
    try:
        child_pid = int(parent.stdout.readline())
        assert _wait_for(marks, "ready", 30), "the child did not start"
        time.sleep(0.5)           # the death signal of the ended thread would have come by now
        assert "sigterm" not in marks.read_text().split(), \
            "the child was stopped when the thread that started it ended"
        parent.kill()             # the parent process dies, without a word to its child
        parent.wait(timeout=10)
        assert _wait_for(marks, "sigterm", 10), "the child did not stop with its parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        if child_pid is not None:
            try:
                os.kill(child_pid, 9)
            except ProcessLookupError:
                pass      # it ended, as it should
