"""Benchmark: the user's whole commands that wait on the four-process
lockstep, timed as a user runs them (wall seconds of the process, set-up
of the environment excluded: the venv and the FMU exist).

- ``v15 faults`` (the whole catalogue; target <= 40 s);
- ``v15 demo`` (the main job on its defaults; target <= 40 s);
- ``v15 run --lockstep --planner sinewave --duration 10`` (target <= 2.5 s).

Each command runs ``--runs`` times; the figure is the median. The baseline,
measured in the same rounds and taking turns with the commands, is a fixed
amount of CPU work in a fresh interpreter (``python -c`` adding up 25
million integers, one core), so that a ratio holds when the shared machine's
speed drifts: ratio = command / baseline.

    .venv/bin/python benchmarks/bench_commands.py [--runs 3] [--only faults,demo,run10] [--json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS_S = {"faults": 40.0, "demo": 40.0, "run10": 2.5}
BASELINE = "s = 0\nfor i in range(25_000_000):\n    s += i\n"


def _time(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def command(name: str, folder: Path, k: int) -> list[str]:
    v15 = [sys.executable, "-m", "v15hil.cli"]
    if name == "faults":
        return v15 + ["faults", "--quiet", "--out", str(folder / f"faults{k}")]
    if name == "demo":
        return v15 + ["demo", "--quiet", "--out", str(folder / f"demo{k}")]
    if name == "run10":
        return v15 + ["run", "--lockstep", "--planner", "sinewave", "--duration", "10",
                      "--record", str(folder / f"run10-{k}.mcap"), "--quiet"]
    raise SystemExit(f"unknown command {name!r}: expected faults, demo or run10")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--only", default="run10,faults,demo",
                    help="comma-separated: run10, faults, demo")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    times: dict[str, list[float]] = {n: [] for n in names}
    base: list[float] = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="v15-bench-commands-") as tmp:
        folder = Path(tmp)
        for k in range(args.runs):
            base.append(_time([sys.executable, "-c", BASELINE]))
            for n in names:
                times[n].append(_time(command(n, folder, k)))
    med = statistics.median
    b = med(base)
    out = {"load_average_start": round(load0, 2), "load_average_end": round(os.getloadavg()[0], 2),
           "cores": os.cpu_count(), "baseline_s_median": round(b, 3),
           "baseline_s": [round(x, 3) for x in base]}
    for n in names:
        m = med(times[n])
        out[n] = {"s_median": round(m, 2), "s": [round(x, 2) for x in times[n]],
                  "ratio_to_baseline": round(m / b, 2), "target_s": TARGETS_S[n],
                  "target_met": m <= TARGETS_S[n]}
    if args.json:
        import json

        print(json.dumps({"benchmark": "commands", **out}, indent=1))
        return 0
    print(f"machine: {out['cores']} cores, load average {out['load_average_start']} at the "
          f"start, {out['load_average_end']} at the end")
    print(f"baseline (fixed CPU work in a fresh interpreter): {b:.3f} s median of {base}")
    for n in names:
        d = out[n]
        print(f"{n:7s} {d['s_median']:7.2f} s median of {d['s']}; ratio to the baseline "
              f"{d['ratio_to_baseline']}; target <= {d['target_s']:g} s: "
              f"{'met' if d['target_met'] else 'not met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
