"""Benchmark: the emulator's share of a lockstep run.

20 s of control = 2000 controller cycles of 10 ms with the plant at 1 kHz. Each
cycle: read three encoders and the status register, write three servo drivers
and the watchdog reset (through RegisterClient over the in-process transport),
then ``advance(10)``. Baseline, measured in the same run: the bare plant FMU
stepped 2000 times by 10 ms with the same inputs - the floor no emulator can go
below. Reported: median wall time over runs and the ratio emulator / baseline.
(The whole lockstep budget, controller included, is 0.5 s.)

    .venv/bin/python benchmarks/bench_io_lockstep.py [--runs 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

CYCLES = 2000
BUDGET_S = 0.5


def emulator_run() -> float:
    from hil_interface import addresses as A
    from hil_interface.client import RegisterClient
    from hil_interface.registers import RegisterRead as R, RegisterWrite as W
    from io_emulator.hardware import HardwareEmulator
    from hil_interface.transports.inprocess import InProcessTransport

    with HardwareEmulator() as hw:
        client = RegisterClient(InProcessTransport(hw))
        client.transact([W(A.WATCHDOG_CARD0, 8, 0xFF), W(A.SERVO_ENABLE_CARD0, 8, 1)])
        reads = [R(A.ENCODER[k], 16) for k in range(3)] + [R(A.STATUS_CARD0, 8)]
        t0 = time.perf_counter()
        for i in range(CYCLES):
            client.transact(reads)
            u = 200 if (i // 100) % 2 else -200
            client.transact([W(A.SERVO_DRIVER[0], 16, u), W(A.SERVO_DRIVER[1], 16, -u),
                             W(A.SERVO_DRIVER[2], 16, u), W(A.WATCHDOG_CARD0, 8, 0xFF)])
            hw.advance(10)
        return time.perf_counter() - t0


def plant_run() -> float:
    from plant_fmu.plant import Plant

    with Plant() as plant:
        t0 = time.perf_counter()
        for i in range(CYCLES):
            u = 0.98 if (i // 100) % 2 else -0.98
            plant.set_inputs(servo_voltage=(u, -u, u), servo_enable=True)
            plant.step(0.010)
            plant.outputs()
        return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    emu, base = [], []
    for _ in range(args.runs):
        emu.append(emulator_run())
        base.append(plant_run())
    summary = {
        "benchmark": "io_lockstep_2000_cycles",
        "runs": args.runs,
        "emulator_median_s": statistics.median(emu),
        "baseline_plant_median_s": statistics.median(base),
        "ratio": statistics.median(e / b for e, b in zip(emu, base)),
        "per_cycle_us": statistics.median(emu) / CYCLES * 1e6,
        "budget_s_whole_lockstep": BUDGET_S,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"2000 cycles of 10 ms, {args.runs} runs: emulator + register I/O "
              f"{summary['emulator_median_s']:.3f} s (median, {summary['per_cycle_us']:.0f} us "
              f"per cycle); bare plant {summary['baseline_plant_median_s']:.3f} s; ratio "
              f"{summary['ratio']:.2f}; whole lockstep budget {BUDGET_S} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
