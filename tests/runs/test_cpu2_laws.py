"""CPU_2's laws in the four-process run (lockstep): the switch PI ->
impedance -> PI over Zenoh without a jump, the impedance parameters changed
live (a bad value refused, the running law untouched), CPU_0's force sensor
opened for the impedance law and closed after it, and the arm pushing on the
table under impedance control with the force fed from CPU_0's LOOPREAD data,
settling to the contact force of the in-process scenario."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.impedance.scenarios import Q_START as Q_IMP
from robot_model.pinocchio_model import PinocchioArm
from controller.setpoint_file import write_setpoints

from .conftest import overloaded, read, wait_until

PERIOD = 0.01
ARM = PinocchioArm("v15")


def _states(rec) -> list[dict]:
    return rec.of("cpu2/state")


def _first(states, law: str, after_ms: int = 0) -> int:
    """Index of the first state of ``law`` at or after ``after_ms``."""
    return next(i for i, s in enumerate(states) if s["law"] == law and s["t_ms"] >= after_ms)


def test_switch_pi_impedance_pi_without_a_jump_and_live_parameters(config, start_run):
    cfg = config(mode="lockstep", duration_s=3.5, q_start=Q_IMP)
    run = start_run(cfg)
    ctl = run.layout.control("cpu2")

    # refused, naming what is wrong; nothing queued
    bad = run.ask(ctl, {"command": "controller", "name": "impedance", "params": {"b": -1}})
    assert not bad["ok"] and "impedance b" in bad["error"]
    bad = run.ask(ctl, {"command": "controller", "name": "impedance", "params": {"stiffness": 1}})
    assert not bad["ok"] and "'stiffness'" in bad["error"]
    bad = run.ask(ctl, {"command": "controller", "name": "fuzzy"})
    assert not bad["ok"] and "unknown controller 'fuzzy'" in bad["error"]
    ok = run.ask(ctl, {"command": "controller", "name": "impedance", "params": {"b": 130},
                       "at_ms": 1000})
    assert ok["ok"] and ok["parameters"]["b"] == [130.0] * 3
    busy = run.ask(ctl, {"command": "controller", "name": "pi"})
    assert not busy["ok"] and "in progress" in busy["error"]

    wait_until(lambda: run.t_ms >= 1500, 60, "t >= 1.5 s")
    status = run.ask(ctl, {"command": "status"})
    assert status["law"] == "impedance" and status["devices_opened"] == ["force"]
    before = status["law_parameters"]
    for msg, name in (({"b": "soft"}, "b"), ({"k_z": -3}, "impedance k"),
                      ({"threshold_N": -1}, "threshold_N"), ({"K_Q": 1}, "'K_Q'"),
                      ({"period_ms": 20}, "period_ms")):
        r = run.ask(ctl, {"command": "parameters", **msg})
        assert not r["ok"] and name in r["error"], (msg, r)
    assert run.ask(ctl, {"command": "status"})["law_parameters"] == before
    r = run.ask(ctl, {"command": "parameters", "law": "impedance", "b_z": 200})
    assert r["ok"] and r["parameters"]["b"] == [130.0, 130.0, 200.0]
    assert run.ask(ctl, {"command": "parameters", "law": "pi", "K_P": 1})["ok"] is False
    r = run.ask(ctl, {"command": "controller", "name": "pi", "at_ms": 2500})
    assert r["ok"]
    run.wait()
    run.stop()
    rec = read(run.record_path)
    states = _states(rec)
    assert len(states) == 350
    i_imp = _first(states, "impedance")
    i_pi = _first(states, "pi", after_ms=states[i_imp]["t_ms"])
    assert states[i_imp]["t_ms"] >= 1000 and states[i_pi]["t_ms"] >= 2500
    assert all(s["law"] == "impedance" for s in states[i_imp:i_pi])
    # the new b_z reached the law from a cycle after the request
    assert states[i_pi - 1]["law_state"]["b"] == [130.0, 130.0, 200.0]

    counts = np.array([s["servo_counts"] for s in states])
    hold = np.abs(np.median(counts[50:95], axis=0))   # PI holding against gravity
    for i in (i_imp, i_pi):
        window = counts[i - 10:i + 30]
        jump = np.abs(np.diff(window, axis=0)).max()
        # a cold start (integral zero) would drop the holding counts at once
        assert jump <= 3, (states[i]["t_ms"], window)
        assert hold.max() > 3 * 3
    # the commanded motion is continuous: the impedance model starts at rest
    # at the held tool position, and the tool point (plant truth) moves
    # little around each switch - unlike the run's own cold start at t = 0
    # (the PI law from zero counts: joint 2 sags under gravity)
    first = states[i_imp]["law_state"]
    np.testing.assert_allclose(first["x_desired"], first["x_measured"], atol=1e-5)
    plant = rec.of("hardware/plant")
    tp = np.array([p["t_ms"] for p in plant])
    tips = np.array([ARM.tip_position(p["q"]) for p in plant])
    cold_sag = np.abs(tips[tp <= 300] - tips[0]).max()
    assert cold_sag > 1.5e-3
    for i in (i_imp, i_pi):
        t0 = states[i]["t_ms"]
        near = (tp >= t0 - 100) & (tp <= t0 + 300)
        at = tips[np.searchsorted(tp, t0)]
        assert np.abs(tips[near] - at).max() < 0.5e-3, t0
    # CPU_0's force sensor looped only while the impedance law needed it,
    # and its samples fed the law
    force = rec.of("cpu0/force/data")
    assert force and 1000 <= force[0]["t_ms"] < states[i_imp]["t_ms"]
    assert force[-1]["t_ms"] <= states[i_pi]["t_ms"] + 20
    fed = [s["law_state"]["force"] for s in states[i_imp:i_pi] if s["law_state"]["fresh_force"]]
    assert len(fed) >= i_pi - i_imp - 1 and np.abs(fed).max() > 0.0
    kinds = [(e["kind"], e.get("stage")) for e in rec.of("cpu2/events")]
    assert kinds.count(("controller", "running")) == 2


def _table_file(path, q0, x_c, hold_s: float, ramp_s: float, total_s: float) -> None:
    """Hold q0, then a cosine ramp of the tool command down to x_c, then hold."""
    n = int(round(total_s / PERIOD))
    t = np.arange(n) * PERIOD
    s = np.clip((t - hold_s) / ramp_s, 0.0, 1.0)
    blend = 0.5 - 0.5 * np.cos(np.pi * s)
    x0 = ARM.tip_position(q0)
    q = np.empty((n, 3))
    guess = np.asarray(q0, float)
    from controller.impedance.inverse_kinematics import PositionIK

    ik = PositionIK.for_robot("v15", ARM)
    for k in range(n):
        guess = ik.solve(x0 + blend[k] * (x_c - x0), guess)
        assert ik.residual < 1e-6
        q[k] = guess
    write_setpoints(path, t, q, header={"robot": "v15", "period_s": PERIOD})


def test_impedance_contact_in_four_processes_settles_like_the_scenario(config, start_run,
                                                                      tmp_path):
    """The arm, under impedance control from the first cycle, is commanded
    (a 0.35 s ramp, within the step rule's acceleration) to 0.1 m below a
    table 0.05 m under the tool. The law's equilibrium on the table is F = k (surface - command) = k depth. Held in
    contact, the force does not settle to a value: the joints stick and slip
    (about 2.3 counts of stiction, about 2 N per count at the tool), and the
    force sample the law uses is one period old (CPU_0's LOOPREAD sample of
    tick t is seen by CPU_2 at t + 10 ms), which turns the wander of the
    in-process scenario (std about 3 N) into a slow hunt between about 10
    and 30 N. The in-process scenario with the same one-period delay is the
    reference: the same mean (within 4 N: a 2 s window holds 2-3 swings of
    about +-10 N) and a hunt of the same size (std within a factor 2)."""
    from experiments.impedance.scenarios import simulate

    gap, depth, k = 0.05, 0.10, 200.0
    law = {"b": 500.0, "adaptation": True, "k": k}
    # the in-process scenario: PI, bias, switch at 1 s, the command steps at 1.5 s
    ref = simulate("adaptive-contact", {"duration_s": 6.0, "t_event": 1.5,
                                        "force_delay_cycles": 1, **law})
    q0 = np.asarray(Q_IMP)
    x0 = ARM.tip_position(q0)
    surface = float(x0[2] - gap)
    x_c = x0.copy()
    x_c[2] = surface - depth
    path = tmp_path / "table.sp"
    _table_file(path, q0, x_c, hold_s=0.5, ramp_s=0.35, total_s=6.0)
    cfg = config(mode="lockstep", duration_s=6.0, planner="file", setpoints=str(path),
                 controller="impedance", controller_params=law,
                 plant_overrides={"surface_enabled": True, "surface_height": surface})
    run = start_run(cfg)
    run.wait()
    summary = run.stop()
    assert summary["faults"] == []
    states = _states(read(run.record_path))
    assert all(s["law"] == "impedance" for s in states)
    t = np.array([s["t_ms"] for s in states]) / 1000.0
    ls = [s["law_state"] for s in states]
    fz = np.array([x["force"][2] for x in ls])
    z = np.array([x["x_measured"][2] for x in ls])
    tail = t >= t[-1] - 2.0
    # resting on the surface (1e5 N/m: 20 N press it in by 0.2 mm), in
    # contact all the time (above the 5 N release force of the adaptation)
    assert np.abs(z[tail] - surface).max() < 1.5e-3
    assert fz[tail].min() > 5.0
    ref_tail = ref.t >= ref.t[-1] - 2.0
    f_ref = ref.force_z[ref_tail]
    assert not np.any(np.isnan(f_ref))
    assert fz[tail].mean() == pytest.approx(k * depth, abs=4.0)
    assert f_ref.mean() == pytest.approx(k * depth, abs=4.0)
    assert fz[tail].mean() == pytest.approx(f_ref.mean(), abs=4.0)
    assert 0.5 < fz[tail].std() / f_ref.std() < 2.0
    # the force came from CPU_0's LOOPREAD (every cycle a fresh sample), and
    # the damping adaptation, which only the sensed force drives, raised b
    assert sum(x["fresh_force"] for x in ls) >= len(ls) - 1
    b = np.array([x["b"][2] for x in ls])
    assert b.max() > 2000.0 and b[0] == pytest.approx(500.0) and b[-1] == pytest.approx(1000.0)


def test_realtime_switch_to_impedance_and_back(config, start_run):
    """Real time: the force sensor opens in a worker thread while PI keeps
    the period; the switch starts with the first sample and does not jump.
    (The switch is asked for after 1 s, when the PI loop has caught up with
    the start's sag: the switch holds the measured angles, so while the arm
    still lags its setpoint the hold itself drops the PI's proportional
    part - docs/runtime.md.)"""
    cfg = config(mode="realtime", duration_s=3.5, q_start=Q_IMP)
    run = start_run(cfg)
    ctl = run.layout.control("cpu2")
    wait_until(lambda: run.t_ms >= 1000, 30, "t >= 1 s")
    assert run.ask(ctl, {"command": "controller", "name": "impedance"})["ok"]
    wait_until(lambda: run.t_ms >= 2000, 30, "t >= 2 s")
    assert run.ask(ctl, {"command": "status"})["law"] == "impedance"
    assert run.ask(ctl, {"command": "controller", "name": "pi"})["ok"]
    run.wait()
    summary = run.stop()
    why = overloaded(summary)
    if why:
        pytest.skip(why)
    assert summary["faults"] == []
    states = _states(read(run.record_path))
    i_imp = _first(states, "impedance")
    i_pi = _first(states, "pi", after_ms=states[i_imp]["t_ms"])
    counts = np.array([s["servo_counts"] for s in states])
    for i in (i_imp, i_pi):
        assert np.abs(np.diff(counts[i - 10:i + 30], axis=0)).max() <= 3
    fresh = [s["law_state"]["fresh_force"] for s in states[i_imp:i_pi] if "law_state" in s]
    assert len(fresh) > 50 and np.mean(fresh) > 0.9
