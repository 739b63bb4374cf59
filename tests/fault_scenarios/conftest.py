"""Fixtures of the fault scenario tests: the whole catalogue run once (real
processes, real Zenoh on loopback ports of their own, the real FMU), and a
check that no process outlives the runs."""

from __future__ import annotations

import os
import time

import pytest


def _live_children() -> dict[int, int]:
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                rest = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if rest[0] != "Z":
            out[int(d)] = int(rest[1])
    return out


def descendants() -> set[int]:
    """Live descendants of this process (multiprocessing's resource tracker,
    one helper for the life of its parent, left out)."""
    procs = _live_children()
    found, todo = set(), [os.getpid()]
    while todo:
        p = todo.pop()
        for pid, ppid in procs.items():
            if ppid == p and pid not in found:
                found.add(pid)
                todo.append(pid)
    out = set()
    for pid in found:
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                if b"resource_tracker" in fh.read():
                    continue
        except OSError:
            continue
        out.add(pid)
    return out


@pytest.fixture(scope="session")
def catalogue_results(tmp_path_factory):
    """name -> (ScenarioResult, its dict) for every catalogue scenario."""
    from controller.fault_scenarios.runner import run_scenario
    from controller.fault_scenarios.scenario import find_scenarios

    before = descendants()
    out = tmp_path_factory.mktemp("faults")
    results = {}
    for s in find_scenarios([]):
        r = run_scenario(s, out)
        results[s.name] = (r, r.as_dict())
    deadline = time.monotonic() + 10.0
    while descendants() - before and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not descendants() - before, "processes outlived the scenario runs"
    return results
