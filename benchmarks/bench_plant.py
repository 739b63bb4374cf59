"""Plant FMU speed: 20 s of simulated time under a 100 Hz zero-order-hold input.

Paths measured (each several times, medians):
- simulate_fmu: fmpy's simulate_fmu with an input signal (the path users take),
  with the FMU extracted and its model description read once beforehand;
- lean loop: one FMU instance, per 10 ms: set inputs, doStep, read joint
  angles, currents and energy (plant_fmu.plant.Plant with a Probe, the
  planner's path);
- model only (baseline): one doStep over the whole 20 s with constant inputs:
  the same 20 000 internal RK4 steps with no FMI calls in between.

The difference lean loop - model only is the FMI call overhead of 2000 cycles.
Target: <= 100 ms per 20 s run (>= 200x real time).

    .venv/bin/python benchmarks/bench_plant.py [--runs 7] [--json]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu

sys.path.insert(0, str(Path(__file__).parent))
from common import median_time, report  # noqa: E402

from plant_fmu.build import fmu_path  # noqa: E402
from plant_fmu.plant import Plant  # noqa: E402

SIM_S = 20.0
PERIOD = 0.01


def voltages(n: int) -> np.ndarray:
    k = np.arange(n)
    return np.stack([2.0 * np.sin(k / 50), 0.3 * np.sin(k / 37) + 0.05, -0.3 * np.sin(k / 29)], 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    fmu = fmu_path()
    n = int(round(SIM_S / PERIOD))
    v = voltages(n)
    t = np.arange(n) * PERIOD
    # In Co-Simulation fmpy sets inputs at the communication points; with the
    # samples on those points a plain table is already a zero-order hold (the
    # repeated-time form of plant_fmu.signals is what Model Exchange needs, and
    # fmpy scans its event list linearly at every step)
    signal = np.zeros(n, dtype=[("time", float), ("servo_voltage[1]", float),
                                ("servo_voltage[2]", float), ("servo_voltage[3]", float),
                                ("force_ext[1]", float), ("force_ext[2]", float),
                                ("force_ext[3]", float), ("servo_enable", bool)])
    signal["time"] = t
    for j in range(3):
        signal[f"servo_voltage[{j + 1}]"] = v[:, j]
    signal["servo_enable"] = True
    unzipdir = extract(str(fmu))
    md = read_model_description(unzipdir)

    def user_path():
        r = simulate_fmu(unzipdir, model_description=md, fmi_type="CoSimulation", stop_time=SIM_S,
                         output_interval=PERIOD, input=signal, output=["q[1]", "energy_total"])
        assert len(r) >= n

    def user_path_no_input():
        simulate_fmu(unzipdir, model_description=md, fmi_type="CoSimulation", stop_time=SIM_S,
                     output_interval=PERIOD, start_values={"servo_enable": True},
                     output=["q[1]", "energy_total"])

    plant = Plant()
    probe = plant.probe(["q[1]", "q[2]", "q[3]", "current[1]", "current[2]", "current[3]",
                         "energy_total"])

    def lean_loop():
        plant.reset()
        plant.set_inputs(servo_enable=True)
        for k in range(n):
            plant.set_inputs(servo_voltage=v[k])
            plant.step(PERIOD)
            probe.read()

    def model_only():
        plant.reset()
        plant.set_inputs(servo_enable=True, servo_voltage=v[0])
        plant.step(SIM_S)

    res = {
        "model only (baseline)": median_time(model_only, args.runs),
        "lean loop": median_time(lean_loop, args.runs),
        "simulate_fmu with input": median_time(user_path, args.runs),
        "simulate_fmu, no input signal": median_time(user_path_no_input, args.runs),
    }
    base = res["model only (baseline)"]["median_s"]
    lean = res["lean loop"]["median_s"]
    user = res["simulate_fmu with input"]["median_s"]
    res["lean loop / baseline"] = f"{lean / base:.2f}x"
    res["simulate_fmu / baseline"] = f"{user / base:.2f}x"
    res["FMI call overhead per 10 ms cycle"] = f"{(lean - base) / n * 1e6:.1f} us"
    no_in = res["simulate_fmu, no input signal"]["median_s"]
    res["fmpy input handling per 10 ms step"] = f"{(user - no_in) / n * 1e6:.0f} us"
    res["fmpy stepping + recording per 10 ms step"] = f"{(no_in - base) / n * 1e6:.0f} us"
    res["lean loop real-time factor"] = f"{SIM_S / lean:.0f}x"
    res["simulate_fmu real-time factor"] = f"{SIM_S / user:.0f}x"
    res["target <= 100 ms (lean, simulate_fmu)"] = (
        f"{'met' if lean <= 0.1 else 'MISSED'}, {'met' if user <= 0.1 else 'MISSED'}")
    plant.close()
    report("plant FMU, 20 s simulated at 100 Hz ZOH input", res, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
