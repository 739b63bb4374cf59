"""Benchmark: the user's whole commands that wait on the four-process
lockstep, timed as a user runs them (wall seconds of the process, set-up
of the environment excluded: the venv and the FMU exist).

- ``v15 faults`` (the whole catalogue; target <= 40 s);
- ``v15 demo`` (the main job on its defaults; target <= 40 s);
- ``v15 run --lockstep --planner sinewave --duration 10`` (target <= 2.5 s);
- ``v15 --help`` (``help``: CPU seconds, user + sys of the process, not wall
  seconds; target <= 0.4 s; docs/runtime.md, Start-up).

Each command runs ``--runs`` times; the figure is the median. The baseline,
measured in the same rounds and taking turns with the commands, is a fixed
amount of CPU work in a fresh interpreter (``python -c`` adding up 25
million integers, one core), so that a ratio holds when the shared machine's
speed drifts: ratio = command / baseline. ``help``'s baseline is the CPU
seconds of an interpreter that does nothing (``python -c pass``), in the
same rounds: its ratio says how many empty interpreters ``v15 --help`` costs.

    .venv/bin/python benchmarks/bench_commands.py [--runs 3] [--only faults,demo,run10,help] [--json]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS_S = {"faults": 40.0, "demo": 40.0, "run10": 2.5, "help": 0.4}
CPU_TIMED = {"help"}           # CPU seconds of the process, against an empty interpreter's
BASELINE = "s = 0\nfor i in range(25_000_000):\n    s += i\n"
EMPTY = [sys.executable, "-c", "pass"]


def _time(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _cpu(cmd: list[str]) -> float:
    """User + sys CPU seconds of ``cmd``'s process (and of any child it waited for)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def command(name: str, folder: Path, k: int) -> list[str]:
    v15 = [sys.executable, "-m", "v15hil.cli"]
    if name == "faults":
        return v15 + ["faults", "--quiet", "--out", str(folder / f"faults{k}")]
    if name == "demo":
        return v15 + ["demo", "--quiet", "--out", str(folder / f"demo{k}")]
    if name == "run10":
        return v15 + ["run", "--lockstep", "--planner", "sinewave", "--duration", "10",
                      "--record", str(folder / f"run10-{k}.mcap"), "--quiet"]
    if name == "help":
        return v15 + ["--help"]
    raise SystemExit(f"unknown command {name!r}: expected faults, demo, run10 or help")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--only", default="run10,faults,demo",
                    help="comma-separated: run10, faults, demo, help")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    times: dict[str, list[float]] = {n: [] for n in names}
    base: list[float] = []
    empty: list[float] = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="v15-bench-commands-") as tmp:
        folder = Path(tmp)
        for k in range(args.runs):
            if set(names) - CPU_TIMED:
                base.append(_time([sys.executable, "-c", BASELINE]))
            if CPU_TIMED & set(names):
                empty.append(_cpu(EMPTY))
            for n in names:
                timer = _cpu if n in CPU_TIMED else _time
                times[n].append(timer(command(n, folder, k)))
    med = statistics.median
    b = med(base) if base else float("nan")
    e = med(empty) if empty else float("nan")
    out = {"load_average_start": round(load0, 2), "load_average_end": round(os.getloadavg()[0], 2),
           "cores": os.cpu_count(), "baseline_s_median": round(b, 3),
           "baseline_s": [round(x, 3) for x in base],
           "empty_cpu_s_median": round(e, 3), "empty_cpu_s": [round(x, 3) for x in empty]}
    for n in names:
        m = med(times[n])
        digits = 3 if n in CPU_TIMED else 2
        out[n] = {"s_median": round(m, digits), "s": [round(x, digits) for x in times[n]],
                  "ratio_to_baseline": round(m / (e if n in CPU_TIMED else b), 2),
                  "target_s": TARGETS_S[n], "target_met": m <= TARGETS_S[n]}
    if args.json:
        import json

        print(json.dumps({"benchmark": "commands", **out}, indent=1))
        return 0
    print(f"machine: {out['cores']} cores, load average {out['load_average_start']} at the "
          f"start, {out['load_average_end']} at the end")
    if base:
        print(f"baseline (fixed CPU work in a fresh interpreter): {b:.3f} s median of "
              f"{out['baseline_s']}")
    if empty:
        print(f"baseline (CPU of an empty interpreter, python -c pass): {e:.3f} s median of "
              f"{out['empty_cpu_s']}")
    for n in names:
        d = out[n]
        unit = "CPU s" if n in CPU_TIMED else "s"
        print(f"{n:7s} {d['s_median']:7.3g} {unit} median of {d['s']}; ratio to the baseline "
              f"{d['ratio_to_baseline']}; target <= {d['target_s']:g} {unit}: "
              f"{'met' if d['target_met'] else 'not met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
