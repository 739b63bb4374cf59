"""CPU_1's upload area is bounded (controller/processes/cpu1/upload.py): fed
six minutes of 100 Hz setpoints and states shaped as a run's, it keeps the
most recent CAPACITY of each and its memory stops growing at the stated
bound."""

from __future__ import annotations

import tracemalloc

import numpy as np

from controller.processes.cpu1.upload import CAPACITY, UploadArea


def _setpoint(t):
    return {"t_ms": t, "q": np.array([0.7853 + 1e-5 * t, -0.7853, -0.524]),
            "qd": np.array([0.0123456789, 0.0, -0.0012345678]), "planner": "sinewave"}


def _state(t):
    return {"t_ms": t, "cycle": t // 10, "q": [0.78530012345, -0.78530012345, -0.52400012345],
            "setpoint": [0.78530012345, -0.78530012345, -0.52400012345], "fresh": True,
            "servo_counts": [12, -1000, 345], "servo_on": True, "faults": 0, "mode": "running",
            "homed": [True, True, True], "stale": 0, "planner_alive": True, "law": "pi",
            "law_state": {"integral": [0.0123456789, -1.23456789, 0.000123456789]},
            "seq": t // 10}


def test_six_minutes_at_100_hz_stay_within_the_bound():
    area = UploadArea()
    tracemalloc.start()
    try:
        sizes = []
        for k in range(36_000):                         # 360 s at 100 Hz
            t = 10 * k
            area.add("setpoints", _setpoint(t))
            area.add("state", _state(t))
            if k % CAPACITY == CAPACITY - 1:
                sizes.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    assert len(area) == 2 * CAPACITY
    # full after two minutes; from then on the memory stands (within 2 %)
    assert max(sizes) < 1.02 * sizes[0]
    assert sizes[-1] < 9.5e6, sizes                     # the stated bound: about 9 MB
    recent = area.records("state", n=3)
    assert [r["t_ms"] for r in recent] == [359_970, 359_980, 359_990]
    assert area.records("setpoints", since_ms=359_990)[0]["q"][0] == 0.7853 + 1e-5 * 359_990
    oldest = area.records("state")[0]["t_ms"]
    assert oldest == 10 * (36_000 - CAPACITY)
