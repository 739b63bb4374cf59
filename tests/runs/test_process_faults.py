"""Processes dying mid-run: the others see it through liveliness at once.
Killing CPU_1: CPU_2 holds the last setpoint and reports it. Killing CPU_2:
the hardware watchdog (0xff: about 20 ms) cuts servo power and the brakes
of joints 2 and 3 hold the arm."""

from __future__ import annotations

import numpy as np
import pytest

from .conftest import overloaded, read, wait_until

SINE = {"amplitude": [0.1, 0.05, 0.05], "frequency": 0.5}


def _run_and_kill(start_run, cfg, victim, at_ms):
    run = start_run(cfg)
    wait_until(lambda: run.t_ms >= at_ms, 60, f"t >= {at_ms} ms")
    run.kill(victim)
    run.wait()
    summary = run.stop()
    return summary, read(run.record_path)


def test_killing_cpu1_cpu2_holds_the_last_setpoint(config, start_run):
    cfg = config(mode="lockstep", duration_s=3.0, planner="sinewave", planner_params=SINE)
    summary, rec = _run_and_kill(start_run, cfg, "cpu1", 1000)
    events = rec.of("events")
    lost = [e for e in events if e["kind"] == "planner_lost"]
    assert len(lost) == 1, events
    held = np.array(lost[0]["setpoint"])
    state = rec.of("cpu2/state")
    after = [s for s in state if s["t_ms"] > lost[0]["t_ms"]]
    before = [s for s in state if s["t_ms"] < lost[0]["t_ms"]]
    assert len(after) > 100            # the controller went on to the end
    assert before[-1]["planner_alive"] and not after[0]["planner_alive"]
    # the held setpoint is the last one applied, one of the last two sent (in
    # lockstep a setpoint counts once its tick is done: cpu1 may have died
    # after sending its last one but before finishing that tick)
    sent = rec.of("cpu1/setpoint")
    np.testing.assert_array_equal(held, before[-1]["setpoint"])
    assert any(np.array_equal(held, s["q"]) for s in sent[-2:])
    for s in after:
        np.testing.assert_array_equal(s["setpoint"], held)
        assert s["servo_on"] and s["faults"] == 0 and not s["fresh"]
    # the arm settles at the held setpoint
    assert np.abs(np.array(after[-1]["q"]) - held).max() < 2e-3
    assert any("cpu1" in f for f in summary["faults"])
    assert summary["exit_codes"]["cpu1"] == -9


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_killing_cpu2_the_watchdog_cuts_power_and_the_brakes_hold(config, start_run, mode):
    cfg = config(mode=mode, duration_s=2.5, planner="sinewave", planner_params=SINE, nice=-10)
    summary, rec = _run_and_kill(start_run, cfg, "cpu2", 1000)
    state = rec.of("cpu2/state")
    t_last = state[-1]["t_ms"]                # the last cycle we know of
    if mode == "realtime" and state[-1]["faults"]:
        # soft real time on a shared machine: a process not scheduled for
        # longer than the watchdog time tripped it before the kill
        why = overloaded(summary)
        if why is None:
            raise AssertionError(f"the controller faulted before it was killed: "
                                 f"{summary['faults']}")
        pytest.skip(f"{why}: the controller had faulted before it was killed")
    power = [e for e in rec.of("hardware/events") if e["kind"] == "power"]
    off = [e for e in power if not e["servo_powered"]]
    assert len(off) == 1 and "watchdog" in off[0]["text"]
    cut = off[0]["cut_at_ms"]
    # its last cycle reloaded 0xff (20 ms); it may have died after the reload
    # of a cycle whose state it did not publish yet (one period more)
    assert 20 <= cut - t_last <= 30 + (0 if mode == "lockstep" else 3)
    plant = rec.of("hardware/plant")
    later = [p for p in plant if p["t_ms"] >= cut + 50]
    assert len(later) > 20
    assert all(not p["servo_powered"] and p["brake_engaged"] for p in later)
    q = np.array([p["q"] for p in later])
    assert np.abs(q[:, 1:] - q[0, 1:]).max() < 1e-3      # joints 2 and 3 held by the brakes
    assert np.abs(np.array(later[-1]["qd"])).max() < 1e-3
    assert summary["exit_codes"]["cpu2"] == -9
