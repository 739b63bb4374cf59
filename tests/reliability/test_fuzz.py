"""Property-based tests of every parser and loader (hypothesis): whatever
the input - a mutated valid file, random text or bytes - the outcome is
accepted or refused with the project's one-line error, never another
exception; a refused register request or CAN frame leaves every register as
it was; every input is done within its time limit. Modest example counts
here; benchmarks/fuzz.py runs 10^5 inputs per parser."""

from __future__ import annotations

import logging
import time

import pytest
from hypothesis import HealthCheck, given, settings

from tests.reliability.targets import TARGETS

LIMIT_S = 10.0          # per input, generous for a loaded machine (typical: milliseconds)
EXAMPLES = {"io_script": 60, "can_frame": 150, "register_request": 150}


def _property(name):
    fn, strategy = TARGETS[name]

    @settings(max_examples=EXAMPLES.get(name, 80), deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.filter_too_much])
    @given(strategy)
    def check(data):
        t0 = time.perf_counter()
        assert fn(data) in ("ok", "refused")
        assert time.perf_counter() - t0 < LIMIT_S, "an input took too long (a hang?)"

    return check


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_never_a_traceback(name, caplog):
    caplog.set_level(logging.ERROR)
    _property(name)()


@pytest.mark.parametrize("name", ["problem_file", "setpoints", "io_script", "faults", "scenario"])
def test_special_files_are_refused_unread(name):
    """A FIFO without a writer, /dev/zero, /dev/null and a folder: each file
    loader refuses them in one line, at once (a read would block or never end)."""
    from tests.reliability.targets import special_files

    fn, _ = TARGETS[name]
    for path in special_files():
        t0 = time.perf_counter()
        assert fn(path) == "refused", path
        assert time.perf_counter() - t0 < LIMIT_S
