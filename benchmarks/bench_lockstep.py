"""Lockstep controller + emulated hardware: 20 s of control (2000 cycles of the
10 ms PI controller, plant at 1 kHz), virtual time.

Timed per run (fresh runner each run, construction not timed), medians over
the runs:
- lockstep (in-process transport): station.in_process.InProcessRunner.run on
  the sinewave test of the original (all three joints moving), homing skipped;
- lockstep (virtual CAN): the same over python-can's virtual bus (informative);
- baseline, bare plant: the same 20 s stepped by the Plant alone, one doStep
  per 10 ms with its input set (2000 x set_inputs + step), measured in the
  same run - the floor any closed loop on this FMU has;
- baseline, direct closed loop: station.direct_loop.direct_closed_loop, the PI
  law on the bare Plant (the planner's model), which the lockstep run
  reproduces bit for bit.

Target: lockstep median <= 0.5 s (>= 40x real time).

The cases take turns within each run (a load change on a shared machine hits
them alike); the first round is a warm-up.

    .venv/bin/python benchmarks/bench_lockstep.py [--runs 7] [--can-runs 3] [--json]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from common import report  # noqa: E402

SIM_S = 20.0
PERIOD_MS = 10
TARGET_S = 0.5


def sinewave_setpoints(q0: np.ndarray, n: int) -> np.ndarray:
    from controller import signals as S

    amp = np.array([0.3, 0.15, 0.2])
    phase = np.array([0.0, math.pi / 2, math.pi / 4])
    return S.sinewave(q0 - amp * np.sin(phase), amp, [0.25, 0.2, 0.4], phase, n, PERIOD_MS)


def _stats(times: list[float]) -> dict:
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
            "runs": len(times)}


def timed_once(make, run, close) -> float:
    """make() -> obj (untimed), run(obj) timed, close(obj) untimed."""
    obj = make()
    try:
        t0 = time.perf_counter()
        run(obj)
        return time.perf_counter() - t0
    finally:
        close(obj)


def interleaved(cases: dict, runs: dict, warmup: int = 1) -> dict:
    """Time each case ``runs[name]`` times, the cases taking turns (a load
    change on a shared machine then hits all of them alike)."""
    times = {name: [] for name in cases}
    for i in range(warmup + max(runs.values())):
        for name, (make, run, close) in cases.items():
            if i < warmup + runs[name]:
                dt = timed_once(make, run, close)
                if i >= warmup:
                    times[name].append(dt)
    return {name: _stats(t) for name, t in times.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--can-runs", type=int, default=3, help="runs of the (slow) virtual CAN case")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    from station.in_process import InProcessRunner
    from controller.pi_law import PiLaw
    from station.direct_loop import direct_closed_loop
    from robot_model.parameters import load_robot
    from plant_fmu.plant import Plant

    q0 = np.asarray(load_robot("v15").postures["pick_place_start"], dtype=float)
    n = int(round(SIM_S * 1000 / PERIOD_MS))
    sp = sinewave_setpoints(q0, n)
    volts = np.zeros(3)

    def bare(plant):
        set_inputs, step = plant.set_inputs, plant.step
        for _ in range(n):
            set_inputs(servo_voltage=volts, servo_enable=True)
            step(PERIOD_MS / 1000.0)

    energies = {}

    def lockstep(transport):
        def run(r):
            energies[transport] = r.run(sp).energy
        return run

    def direct(plant):
        energies["direct"] = float(np.ptp(direct_closed_loop(
            sp, plant, PiLaw.for_robot("v15"), PERIOD_MS, q_known=q0).energy_total))

    def runner(transport):
        return lambda: InProcessRunner("v15", q_start=q0, transport=transport)

    def plant():
        return Plant("v15", q_start=q0)

    def close(obj):
        obj.close()

    cases = {
        "lockstep_inprocess": (runner("inprocess"), lockstep("inprocess"), close),
        "baseline_bare_plant": (plant, bare, close),
        "baseline_direct_closed_loop": (plant, direct, close),
        "lockstep_virtual_can": (runner("virtual-can"), lockstep("virtual-can"), close),
    }
    runs = {name: args.runs for name in cases}
    runs["lockstep_virtual_can"] = args.can_runs
    results = interleaved(cases, runs)

    med = {k: v["median_s"] for k, v in results.items()}
    results["cycles"] = n
    results["real_time_factor_lockstep"] = round(SIM_S / med["lockstep_inprocess"], 1)
    results["ratio_lockstep_over_bare_plant"] = round(med["lockstep_inprocess"] / med["baseline_bare_plant"], 2)
    results["ratio_lockstep_over_direct_loop"] = round(
        med["lockstep_inprocess"] / med["baseline_direct_closed_loop"], 2)
    results["ratio_virtual_can_over_inprocess"] = round(
        med["lockstep_virtual_can"] / med["lockstep_inprocess"], 2)
    results["energy_J_lockstep_vs_direct"] = [energies["inprocess"], energies["direct"]]
    results["target_s"] = TARGET_S
    results["target_met"] = med["lockstep_inprocess"] <= TARGET_S
    report("lockstep controller + emulated hardware, 20 s of control", results, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
