"""Bring your own controller: ``v15 run --external cpu2`` with the example
of examples/pi_controller.py in CPU_2's place - a program that knows only
the documented protocol (python-can's zenoh interface, the register map,
the setpoint key). The arm tracks CPU_1's sinewave; when the program stops,
the hardware's watchdog cuts servo power."""

from __future__ import annotations

import ast
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.runtime.conftest import overloaded, read, wait_until

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "pi_controller.py"
WAVE = {"amplitude": [0.1, 0.05, 0.05], "frequency": 0.25}


def test_the_example_imports_nothing_of_the_project_and_is_short():
    tree = ast.parse(EXAMPLE.read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module.split(".")[0])
    assert imported <= {"argparse", "json", "math", "struct", "threading", "time", "can", "zenoh"}
    assert len(EXAMPLE.read_text().splitlines()) <= 150


def test_external_needs_real_time(config):
    from v15hil.errors import UserError

    with pytest.raises(UserError, match="--external needs --realtime"):
        config(mode="lockstep", external=("cpu2",), duration_s=1.0)
    with pytest.raises(UserError, match="expected cpu0, cpu1 or cpu2"):
        config(external=("hardware",))


def test_the_example_controller_tracks_the_sinewave_and_the_watchdog_trips(config, tmp_path):
    from controller.runtime.external import endpoints
    from controller.runtime.run import Run

    cfg = config(mode="realtime", planner="sinewave", planner_params=WAVE, external=("cpu2",))
    ep = endpoints(cfg, "cpu2")
    prog = subprocess.Popen([sys.executable, str(EXAMPLE), "--can", ep["can"],
                             "--listen", ep["listen"]])
    run = Run(cfg, record=tmp_path / "byo.mcap")
    try:
        run.start(timeout_s=120.0, external_timeout_s=60.0)
        wait_until(lambda: run.t_ms >= 6000, 60, "t >= 6 s")
        t_kill = run.t_ms
        prog.send_signal(signal.SIGKILL)
        prog.wait(10)

        def cut():
            return [e for e in run.events if e.get("kind") == "power"
                    and not e.get("servo_powered") and "watchdog" in e.get("text", "")]
        wait_until(lambda: cut(), 10, "the watchdog's power cut")
        wait_until(lambda: any(e.get("kind") == "lost" for e in run.events), 10, "cpu2 lost")
        summary = run.stop()
    finally:
        run.close()
        if prog.poll() is None:
            prog.kill()
            prog.wait(10)
    trip = cut()[0]
    assert t_kill <= trip["t_ms"] <= t_kill + 1000
    rec = read(tmp_path / "byo.mcap")
    sp = rec.of("cpu1/setpoint")
    t_sp = np.array([m["t_ms"] for m in sp])
    q_sp = np.array([m["q"] for m in sp])
    plant = [p for p in rec.of("hardware/plant") if 1000 <= p["t_ms"] <= t_kill - 50]
    assert len(plant) >= 300
    # the setpoint in force at each plant sample (the latest one published)
    k = np.searchsorted(t_sp, [p["t_ms"] for p in plant], side="right") - 1
    err = q_sp[k] - np.array([p["q"] for p in plant])
    rms = np.sqrt((err ** 2).mean(axis=0))
    swing = np.ptp(q_sp[k], axis=0)
    assert swing[0] > 0.15                            # the arm really moved
    print("rms mrad", (rms * 1000).round(3).tolist())
    why = overloaded(summary)
    if why and rms.max() >= 2e-3:
        pytest.skip(why)
    assert rms.max() < 2e-3, rms                       # within 2 mrad RMS, every joint
    assert all(p["servo_powered"] for p in plant)
