"""Every way of stopping leaves the robot safe: SIGTERM, SIGINT (Ctrl-C) or
SIGKILL of ``v15 run`` (the supervisor of the run) and of ``v15 ui`` (the
supervisor of the system it started). The hardware process puts servo power
off and the brakes on by itself before it exits; each test kills mid-motion,
then checks the last recorded plant sample and the hardware's final state
(its last line on stderr), and that no process is left.

The emulator's own safe stop (relays opened and locked out whatever the
controller writes) is checked in-process first."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from .conftest import Q_START, _cmdline, alive, descendants, read, started_by

V15 = [sys.executable, "-m", "v15hil.cli"]
FINAL = re.compile(r"v15 hardware: final state at t = (\d+) ms: servo power (on|off), "
                   r"brakes (on|released|unknown)")
# lockstep: a loaded machine slows the run but cannot trip the watchdog before the stop
SINE = ["--lockstep", "--duration", "600", "--planner", "sinewave", "--set", "amplitude=[0.1,0.05,0.05]", "--set", "frequency=0.5"]


def test_the_emulators_safe_stop_cuts_power_and_locks_it_out():
    from hil_interface import addresses as A
    from io_emulator.hardware import HardwareEmulator

    with HardwareEmulator("v15", q_start=Q_START) as hw:
        for card in (A.SERVO_ENABLE_CARD0, A.SERVO_ENABLE_CARD1):
            hw.write(card, 8, 1)
        hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
        hw.write(A.WATCHDOG_CARD1, 8, 0xFF)
        hw.advance(5)
        assert hw.servo_powered
        state = hw.safe_stop()
        assert not state["servo_powered"] and state["brake_engaged"]
        # a controller that goes on writing cannot power the arm again
        hw.write(A.SERVO_ENABLE_CARD0, 8, 1)
        hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
        hw.advance(5)
        assert not hw.servo_powered and hw.plant.outputs().brake_engaged
        assert hw.safe_stop()["servo_powered"] is False        # idempotent


def _wait_recording(path, cycles, timeout_s=150.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size > 100:
            try:
                rec = read(path)
            except Exception:  # noqa: BLE001 - a recording being written
                rec = None
            if rec is not None and len(rec.of("cpu2/state")) >= cycles:
                return rec
        time.sleep(0.2)
    raise AssertionError(f"{path}: no {cycles} controller cycles within {timeout_s} s")


def _stop(p, how: str):
    if how == "SIGINT":          # the terminal: the whole foreground process group
        os.killpg(p.pid, signal.SIGINT)
    else:
        p.send_signal(getattr(signal, how))


def _final_state(stderr: str) -> tuple[int, str, str]:
    found = FINAL.findall(stderr)
    assert len(found) == 1, stderr[-3000:]
    t, power, brakes = found[0]
    return int(t), power, brakes


def _check_safe(rec, stderr: str, how: str, children: set[int]) -> None:
    t_final, power, brakes = _final_state(stderr)
    assert (power, brakes) == ("off", "on"), stderr[-2000:]
    plant = rec.of("hardware/plant")
    assert plant, "no plant sample recorded"
    last = plant[-1]
    if how == "SIGKILL":
        # the supervisor and its recorder died first: the recording ends with
        # the arm still moving; the hardware's own stop came later
        assert last["t_ms"] <= t_final
    else:
        # an orderly stop: the recording ends in the safe state - its last plant
        # sample shows it, or (lockstep: the clock may stop before another plant
        # sample) the controller's servo off is recorded after that sample
        events = rec.of("events")
        off = [e for e in events if e["process"] == "cpu2" and e["kind"] == "servo_off"]
        assert off, [(e["process"], e["kind"]) for e in events][-20:]
        assert (not last["servo_powered"] and last["brake_engaged"]) \
            or off[-1]["t_ms"] >= last["t_ms"], (last, off[-1])
    # every process of the run ends by itself (a generous bound: a loaded machine)
    mine = os.environ.get("PYTEST_CURRENT_TEST", "").rsplit(" (", 1)[0]
    deadline = time.monotonic() + 60
    left = {c for c in children if alive(c)} | started_by(mine)
    while left and time.monotonic() < deadline:
        time.sleep(0.2)
        left = {c for c in children if alive(c)} | started_by(mine)
    assert not left, f"processes outlived the run: {[(c, _cmdline(c)) for c in sorted(left)]}"


@pytest.mark.parametrize("how, mode", [("SIGTERM", "lockstep"), ("SIGINT", "lockstep"),
                                       ("SIGKILL", "lockstep"), ("SIGKILL", "realtime")])
def test_stopping_v15_run_leaves_the_robot_safe(tmp_path, how, mode):
    out = tmp_path / "run.mcap"
    args = SINE if mode == "lockstep" else SINE[3:]
    p = subprocess.Popen(V15 + ["run", *args, "--record", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        rec = _wait_recording(out, 100)
        if mode == "lockstep":      # real time on a loaded machine may have faulted already
            assert rec.of("hardware/plant")[-1]["servo_powered"]   # moving, powered
        children = descendants(p.pid)
        assert len(children) >= 4
        _stop(p, how)
        _, stderr = p.communicate(timeout=90)      # until every child closed stderr
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    if how == "SIGKILL":
        assert p.returncode == -9
    else:
        assert p.returncode == 0, stderr[-2000:]
    _check_safe(read(out), stderr, how, children)


@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT", "SIGKILL"])
def test_stopping_the_ui_that_started_a_system_leaves_the_robot_safe(tmp_path, how):
    from tests.ui.conftest import UiProcess, wait_for

    setpoints = tmp_path / "setpoints"
    setpoints.mkdir()
    ui = UiProcess(tmp_path, setpoints)
    try:
        wait_for(ui.running, 180, "the system started by v15 ui", 0.25)
        rec = _wait_recording(ui.recording, 100)
        assert rec.of("hardware/plant")[-1]["servo_powered"]
        children = descendants(ui.proc.pid)
        assert len(children) >= 4
        ui.proc.send_signal(getattr(signal, how))
        ui.proc.wait(timeout=90)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and any(alive(c) for c in children):
            time.sleep(0.1)
    finally:
        ui.stop()
    stderr = (tmp_path / "ui.log").read_text(errors="replace")
    _check_safe(read(ui.recording), stderr, how, children)
