"""runtime/startup.py: the phases of a process's start-up, in seconds since
its spawn and in CPU seconds."""

from __future__ import annotations

import time

import pytest

from runtime import startup


@pytest.fixture
def fresh(monkeypatch):
    monkeypatch.setattr(startup, "_marks", [])
    monkeypatch.setattr(startup, "_spawned", None)


def test_the_marks_count_from_the_spawn_and_keep_the_cpu_time(fresh):
    startup.set_spawned(time.monotonic() - 0.5)
    startup.mark("interpreter")
    t_end = time.process_time() + 0.02
    while time.process_time() < t_end:      # 20 ms of CPU time between the marks
        pass
    startup.mark("ready")
    m, cpu = startup.marks(), startup.cpu_marks()
    assert list(m) == list(cpu) == ["interpreter", "ready"]
    assert 0.5 <= m["interpreter"] <= m["ready"]
    assert cpu["ready"] - cpu["interpreter"] >= 0.019
    line = startup.timeline()
    assert line.startswith("interpreter 0.5") and "; CPU " in line and line.endswith(" s")


def test_without_a_spawn_time_the_first_mark_is_zero(fresh):
    assert startup.timeline() == "" and startup.marks() == {}
    startup.mark("imported")
    assert startup.marks() == {"imported": 0.0}
