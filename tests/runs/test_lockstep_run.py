"""Lockstep runs of the four real processes: repeatable to the byte, the
file planner replays its file line for line, and the plant follows exactly
the trajectory of the in-process runner fed the same setpoints
(an independent wiring of the same controller and emulator)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from controller.setpoint_file import write_setpoints
from runtime.messages import DeviceSample, Event, Plant, Setpoint, State, check

from .conftest import Q_START, read

PERIOD = 0.01


def move_file(path, seconds=1.0, hold=0.3, dq=(0.15, 0.05, -0.05)):
    """A smooth move (cosine blend) from the start posture, then a hold."""
    n = int(round((seconds + hold) / PERIOD))
    t = np.arange(n) * PERIOD
    s = np.clip(t / seconds, 0.0, 1.0)
    blend = 0.5 - 0.5 * np.cos(np.pi * s)
    q = Q_START + blend[:, None] * np.asarray(dq)
    write_setpoints(path, t, q, header={"robot": "v15", "period_s": PERIOD})
    return t, q


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_two_lockstep_runs_give_the_same_recording(config, start_run, tmp_path):
    recs = []
    for k in range(2):
        cfg = config(mode="lockstep", duration_s=1.5, planner="sinewave",
                     planner_params={"amplitude": [0.1, 0.05, 0.05], "frequency": 1.0})
        run = start_run(cfg, name=f"same{k}")
        run.wait()
        s = run.stop()
        assert s["cycles"] == 150 and s["faults"] == []
        # each process's start-up timeline, read at the stop (runtime/startup.py)
        assert sorted(run.final_stats) == ["cpu0", "cpu1", "cpu2", "hardware"]
        for st in run.final_stats.values():
            phases = list(st["startup_s"])
            assert phases[0] == "interpreter" and phases[-1] == "ready"
            assert list(st["startup_s"].values()) == sorted(st["startup_s"].values())
        recs.append(run.record_path)
    a, b = read(recs[0]), read(recs[1])
    assert a.complete and b.complete
    assert len(a.messages) > 600
    # the processes really moved the arm
    q = np.array([m["q"] for m in a.of("hardware/plant")])
    assert np.ptp(q[:, 0]) > 0.1
    assert sha(recs[0]) == sha(recs[1])
    # every message the processes published fits its type (runtime/messages.py)
    types = {"hardware/plant": Plant, "cpu1/setpoint": Setpoint, "cpu2/state": State,
             "cpu0/motor/data": DeviceSample, "/events": Event}
    checked = 0
    for m in a.messages:
        kind = next((t for suffix, t in types.items() if m.topic.endswith(suffix)), None)
        if kind is not None:
            check(m.decoded(), kind)
            checked += 1
    assert checked > 600


def test_file_planner_replays_the_file_line_for_line(config, start_run, tmp_path):
    from station.in_process import InProcessRunner

    path = tmp_path / "move.txt"
    t, q = move_file(path)
    run = start_run(config(mode="lockstep", planner="file", setpoints=str(path)))
    run.wait()
    summary = run.stop()
    rec = read(run.record_path)
    sent = [m for m in rec.of("cpu1/setpoint") if m["planner"] == "file"]
    # one line per period, in order, each exactly as written (9 digits)
    rows = [m["row"] for m in sent]
    assert rows[:len(t)] == list(range(1, len(t) + 1))
    np.testing.assert_allclose([m["q"] for m in sent[:len(t)]], q, rtol=0, atol=1e-8)
    assert all(m.get("finished") for m in sent[len(t):])
    # the controller applied line k in the cycle after it was sent, every one fresh
    state = rec.of("cpu2/state")
    running = [s for s in state if s["mode"] == "running"]
    assert running and all(s["fresh"] for s in running)
    assert summary["stale_setpoints"] == 0
    applied = np.array([s["setpoint"] for s in state])
    np.testing.assert_allclose(applied[2:len(t) + 1], q[1:], atol=1e-8)

    # the same setpoints through the single-process runner (cycles 0 and 1
    # enable the servos holding the start posture, as the processes did)
    n = len(state)
    sp = np.vstack([q[:1], q[:1], q[1:], np.repeat(q[-1:], n, axis=0)])[:n]
    with InProcessRunner(q_start=q[0], enable_settle_cycles=2) as ref:
        base = ref.run(sp)
    measured = np.array([s["q"] for s in state])
    np.testing.assert_array_equal(measured, base.q_measured)
    counts = np.array([s["servo_counts"] for s in state])
    np.testing.assert_array_equal(counts, base.servo_counts)
    # the run's plant samples, then the hardware's safe stop 5 ms on (as in real time)
    *plant, final = rec.of("hardware/plant")
    assert plant[-1]["t_ms"] == 10 * n and final["t_ms"] == 10 * n + 5
    assert not final["servo_powered"] and final["brake_engaged"]
    assert plant[-1]["energy_J"] - plant[0]["energy_J"] == pytest.approx(base.energy, rel=1e-12)
    assert summary["energy_J"] == pytest.approx(base.energy, abs=1e-5)
