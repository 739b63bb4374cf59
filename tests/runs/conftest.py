"""Fixtures of the runtime tests: a run of the four real processes (real
Zenoh sessions on their own loopback ports, the real FMU), always stopped,
and a check that no test leaves a process behind."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from runtime.run_config import Ports, RunConfig
from robot_model.parameters import load_robot

ROBOT = load_robot("v15")
Q_START = np.asarray(ROBOT.postures["pick_place_start"], dtype=float)


def _children() -> dict[int, int]:
    """pid -> ppid of every live (non-zombie) process."""
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                stat = fh.read()
        except OSError:
            continue
        rest = stat.rsplit(")", 1)[1].split()
        if rest[0] == "Z":
            continue
        out[int(d)] = int(rest[1])
    return out


def alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    return pid in _children()


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def descendants(root: int | None = None) -> set[int]:
    """Live descendants of ``root`` (default: this process), without
    multiprocessing's resource tracker (one helper per parent, for its life)."""
    root = os.getpid() if root is None else root
    procs = _children()
    found, todo = set(), [root]
    while todo:
        p = todo.pop()
        for pid, ppid in procs.items():
            if ppid == p and pid not in found:
                found.add(pid)
                todo.append(pid)
    return {p for p in found if "resource_tracker" not in _cmdline(p)}


def started_by(nodeid: str) -> set[int]:
    """Live processes started during test ``nodeid``, wherever they are now:
    one that lost its parent is re-parented to init, but keeps the
    PYTEST_CURRENT_TEST it inherited."""
    mark = f"PYTEST_CURRENT_TEST={nodeid} (".encode()
    me = os.getpid()
    found = set()
    for pid in _children():
        if pid == me:
            continue
        try:
            with open(f"/proc/{pid}/environ", "rb") as fh:
                env = fh.read()
        except OSError:
            continue
        if mark in env and "resource_tracker" not in _cmdline(pid):
            found.add(pid)
    return found


def killed_leaves_nothing(argv: list[str], children: int, what: str, up_s: float = 120.0,
                          gone_s: float = 20.0, settle_s: float = 0.0) -> None:
    """Start ``argv``, wait until it has ``children`` live descendants (and
    ``settle_s`` more: at work, not broken at start-up), SIGKILL it - it
    cleans nothing up itself - and assert that every one of them is gone
    within ``gone_s``."""
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + up_s
        while len(procs := descendants(p.pid)) < children:
            assert time.monotonic() < deadline and p.poll() is None, f"no {what} came up"
            time.sleep(0.1)
        time.sleep(settle_s)
        assert p.poll() is None and procs <= descendants(p.pid)
        p.kill()
        p.wait()
        deadline = time.monotonic() + gone_s
        while any(alive(w) for w in procs):
            assert time.monotonic() < deadline, f"{what} {sorted(procs)} outlived its parent"
            time.sleep(0.1)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


@pytest.fixture(autouse=True)
def no_orphans(request):
    """Fail a test that leaves a process running - a child, a grandchild, or
    one orphaned by a killed parent; kill it by pid."""
    before = descendants()
    yield

    def left_now() -> set[int]:
        return (descendants() - before) | started_by(request.node.nodeid)

    deadline = time.monotonic() + 10.0
    left = left_now()
    while left and time.monotonic() < deadline:
        time.sleep(0.1)
        left = left_now()
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert not left, f"processes left running: {sorted(left)}"


@pytest.fixture
def config():
    """make(**fields) -> a RunConfig on free ports of its own."""

    def make(**fields) -> RunConfig:
        fields.setdefault("ports", Ports.free())
        return RunConfig(**fields)

    return make


@pytest.fixture
def start_run(tmp_path):
    """start(config, name) -> a started Run (recording in tmp_path), always closed."""
    from station.run import Run

    runs = []

    def start(cfg: RunConfig, name: str = "run", **kw):
        run = Run(cfg, record=tmp_path / f"{name}.mcap", **kw)
        runs.append(run)
        return run.start()

    yield start
    for run in runs:
        run.close()


def overloaded(summary: dict | None = None) -> str | None:
    """Why real-time assertions cannot be judged now, or None: the machine
    runs more than it has cores, or the run's own task statistics show that
    its processes were not scheduled in time (the emulated hardware's 1 kHz
    clock lost more than 5 % of its ticks, or a cycle started a whole
    controller period late)."""
    load = os.getloadavg()[0]
    cores = os.cpu_count() or 1
    if load > cores:
        return f"machine overloaded (load {load:.1f} on {cores} cores)"
    if summary is None:
        return None
    clock = summary.get("tasks", {}).get("hardware", {}).get("hardware.clock")
    if clock and clock["missed"] > 0.05 * (clock["cycles"] + clock["missed"]):
        return (f"processes starved (the hardware clock lost {clock['missed']} of "
                f"{clock['cycles'] + clock['missed']} ticks)")
    late = summary.get("jitter_ms", {}).get("max", 0.0)
    if late >= 10.0:
        return f"processes starved (a controller cycle started {late:.1f} ms late)"
    return None


def wait_until(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def read(path: Path):
    from station.recording.mcap_reader import read_recording

    return read_recording(path)
