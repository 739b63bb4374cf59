"""Fixtures of the fault scenario tests: the whole catalogue run once (real
processes, real Zenoh on loopback ports of their own, the real FMU), and a
check that no process outlives the runs."""

from __future__ import annotations

import time

import pytest

from tests.runs.conftest import descendants


@pytest.fixture(scope="session")
def catalogue_results(tmp_path_factory):
    """name -> (ScenarioResult, its dict) for every catalogue scenario."""
    from experiments.fault_scenarios.runner import run_scenario
    from experiments.fault_scenarios.scenario import find_scenarios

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
