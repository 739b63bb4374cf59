"""The process image in whole lockstep runs of the four processes: a run
with it and the same run without it (``--no-process-image``: every register
access a CAN round trip) record the same bytes - with the PI law under the
sine-wave planner and CAN frames lost for a while, with the impedance law
fed by CPU_0's force LOOPREAD, and while the homing procedure runs - and the
image is really used when on (the CPUs' image counters, far fewer CAN
requests at the hardware) and not at all when off."""

from __future__ import annotations

import argparse
import hashlib
import math
import subprocess
import sys

import numpy as np

from io_emulator.io_parameters import load_io
from robot_model.parameters import load_robot

from .conftest import read

V15 = [sys.executable, "-m", "v15hil.cli"]
SINE = {"amplitude": [0.1, 0.05, 0.05], "frequency": 1.0}
CPUS = ("cpu0", "cpu2")
IO = load_io("v15")
# each joint's home edge (the hardware's figures, as tests/runs/test_cpu2_homed.py has them)
EDGE = np.asarray(IO.home_q) + np.asarray(IO.home_edge_offset_rev) * 2 * math.pi * np.abs(
    np.diag(load_robot("v15").drives.motor_to_joint))


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_both(config, start_run, **settings):
    """The same lockstep run with the image and without: {True/False:
    (summary, {process: its final stats}, recording path)}."""
    out = {}
    for image in (True, False):
        run = start_run(config(mode="lockstep", process_image=image, **settings),
                        name=f"image-{'on' if image else 'off'}")
        run.wait()
        stats = {p: run.ask(run.layout.control(p), {"command": "stats"})
                 for p in ("hardware", *CPUS)}
        out[image] = (run.stop(), stats, run.record_path)
    return out


def requests(stats) -> dict:
    """CAN request frames the hardware served, per CPU."""
    return {cpu: s["requests"] for cpu, s in stats["hardware"]["can"].items()}


def check_image_use(out, cycles: int, loops: int = 1) -> None:
    """With the image: cpu2's cycle and cpu0's loops took their readings
    from the ticks, none mismatched, the CAN requests fell to a few; without
    it: no image, every access over CAN."""
    (on, st_on, _), (off, st_off, _) = out[True], out[False]
    assert on["faults"] == off["faults"]
    assert on["cycles"] == off["cycles"] == cycles
    cpu2, cpu0 = st_on["cpu2"]["image"], st_on["cpu0"]["image"]
    assert cpu2["mismatched"] == 0 and cpu0["mismatched"] == 0, (cpu2, cpu0)
    assert cpu2["images"] > 0 and cpu0["images"] > 0
    assert cpu2["batched"] >= 3 * cpu2["images"]          # the three drivers at least
    for cpu in CPUS:
        assert "image" not in st_off[cpu], st_off[cpu].get("image")
    assert all(s["image_accesses"] == 0 for s in st_off["hardware"]["can"].values())
    req_on, req_off = requests(st_on), requests(st_off)
    for cpu in CPUS:
        assert req_on[cpu] * 5 < req_off[cpu], (req_on, req_off)
    # the accesses the image carried are the round trips it saved
    image_accesses = {cpu: s["image_accesses"] for cpu, s in st_on["hardware"]["can"].items()}
    for cpu in CPUS:
        assert req_on[cpu] + image_accesses[cpu] >= req_off[cpu] - 5 * loops


def test_sine_wave_with_lost_can_frames_records_the_same_bytes(config, start_run):
    # every 50th request frame of each bus lost for 40 ms: the image is
    # withheld then, and the losses hit the same accesses on both runs (a
    # lost frame costs its exchange the CAN timeout in wall time: 0.3 s, far
    # above a late answer on a loaded machine, which would be a loss too)
    drop = {"kind": "can_drop", "every": 50, "start_ms": 200, "duration_ms": 40}
    out = run_both(config, start_run, duration_s=0.5, planner="sinewave", planner_params=SINE,
                   faults=[drop], can_timeout_ms=300)
    check_image_use(out, cycles=50)
    (on, st_on, rec_on), (off, st_off, rec_off) = out[True], out[False]
    assert sha(rec_on) == sha(rec_off)
    dropped = {run: {cpu: s["dropped"] for cpu, s in st["hardware"]["can"].items()}
               for run, st in (("on", st_on), ("off", st_off))}
    assert dropped["on"] == dropped["off"] and dropped["on"]["cpu2"] > 0, dropped
    # while frames were lost, cpu2's cycles went over the register protocol
    assert st_on["cpu2"]["image"]["images"] <= 50 - 4
    assert st_on["cpu2"]["image"]["fallback"] >= 4
    rec = read(rec_on)
    assert rec.complete
    q = np.array([m["q"] for m in rec.of("hardware/plant")])
    assert np.ptp(q[:, 0]) > 0.01                       # the arm followed the sine
    state = rec.of("cpu2/state")
    assert len(state) == 50 and all(s["mode"] == "running" for s in state[5:])


def test_impedance_with_the_force_loop_records_the_same_bytes(config, start_run):
    out = run_both(config, start_run, duration_s=0.4, controller="impedance",
                   controller_params={"b": 500.0, "k": 200.0}, planner="sinewave",
                   planner_params={"amplitude": [0.05, 0.02, 0.02], "frequency": 1.0})
    check_image_use(out, cycles=40, loops=2)
    (on, st_on, rec_on), (off, _, rec_off) = out[True], out[False]
    assert sha(rec_on) == sha(rec_off)
    # both of cpu0's loops (motor state and force sensor) read from the ticks
    assert st_on["cpu0"]["image"]["images"] >= 2 * 35
    rec = read(rec_on)
    force = rec.of("cpu0/force/data")
    assert len(force) >= 35
    states = rec.of("cpu2/state")
    assert all(s["law"] == "impedance" for s in states)
    fed = [s["law_state"]["force"] for s in states if s["law_state"]["fresh_force"]]
    assert len(fed) >= 35 and np.abs(fed).max() > 0.0     # the sensor's noise, at least


def _v15_run(*args):
    p = subprocess.run(V15 + ["run", "--lockstep", *args], capture_output=True, text=True,
                       timeout=240)
    assert p.returncode == 0, p.stderr[-3000:]


def test_homing_records_the_same_bytes_with_no_process_image(tmp_path):
    # joint 1 starts just past its home edge: it finds its reference pulse
    # within the run; the others are still seeking
    q0 = EDGE + np.array([0.004, -0.02, 0.03])
    common = ["--duration", "0.6", "--homing", "run", "--q-start", ",".join(f"{x:.6f}" for x in q0)]
    on, off = tmp_path / "on.mcap", tmp_path / "off.mcap"
    # (v15 run picks free ports of its own)
    _v15_run(*common, "--record", str(on))
    _v15_run(*common, "--record", str(off), "--no-process-image")
    assert sha(on) == sha(off)
    rec = read(on)
    states = rec.of("cpu2/state")
    assert len(states) == 60
    homing = [e["text"] for e in rec.of("cpu2/events")
              if e["kind"] == "message" and e.get("channel") == "homing"]
    assert any("seeking" in t for t in homing), homing


def test_no_process_image_is_an_option_of_the_run_not_of_its_settings():
    from station.process_cli import add_run_options, config_from_args

    p = argparse.ArgumentParser()
    add_run_options(p, process=False)
    args = ["--lockstep", "--duration", "1", "--base-port", "17447"]
    on = config_from_args(p.parse_args(args), supervised=True)
    off = config_from_args(p.parse_args(args + ["--no-process-image"]), supervised=True)
    assert on.process_image is True and off.process_image is False
    # the recording's settings are the same: the image changes how the
    # accesses travel, never what they do
    assert on.describe() == off.describe()
