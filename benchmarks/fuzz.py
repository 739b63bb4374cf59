"""Fuzzing every parser and loader: N inputs each, counted and timed.

    .venv/bin/python benchmarks/fuzz.py [-n 100000] [--targets a,b] [--jobs 2]
                                        [--seed 0] [--limit-s 10] [--json FILE]

The targets and their input generators are tests/reliability/targets.py
(the same ones the suite's hypothesis tests draw from): mutations of valid
inputs (numbers replaced by extreme values, lines dropped, doubled, cut,
nested 2000 deep, unknown keys), random text and bytes, CAN frames and
register requests, operator page commands; first, every file of the corpus
tests/files/bad/ through every file loader, then a FIFO, /dev/zero, /dev/null
and a folder.

Per target: inputs run, accepted, refused (the one-line UserError), tracebacks
(any other exception: the first of each kind is written to build/fuzz/), hangs
(an input over ``--limit-s``, cut by SIGALRM), the wall time and inputs per
second. The invariants of each target (a refused register request or frame
leaves the registers as they were, ...) fail as tracebacks. Exit status 1 if
any traceback or hang. Targets run in ``--jobs`` worker processes.
"""

from __future__ import annotations

import argparse
import json
import logging
import random
import signal
import sys
import time
import traceback
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OUT = ROOT / "build" / "fuzz"
FILE_TARGETS = ("problem_file", "setpoints", "io_script", "faults", "scenario")


class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang()


def run_target(name: str, n: int, seed: int, limit_s: float) -> dict:
    """N inputs of one target; the counts."""
    logging.disable(logging.WARNING)
    warnings.simplefilter("ignore")         # numpy's overflow warnings of refused inputs
    from tests.reliability.targets import GENERATORS, RandomChoices, special_files

    fn, gen = GENERATORS[name]
    signal.signal(signal.SIGALRM, _alarm)
    counts = {"ok": 0, "refused": 0, "tracebacks": 0, "hangs": 0}
    kinds: dict[str, str] = {}
    slowest = 0.0
    inputs = []
    if name in FILE_TARGETS:
        inputs = [p.read_bytes() for p in sorted((ROOT / "tests" / "files" / "bad").iterdir())]
        inputs += special_files()       # a FIFO, devices, a folder: refused, never read
    choices = RandomChoices(random.Random(f"{seed}-{name}"))
    t0 = time.perf_counter()
    for k in range(n):
        data = inputs[k] if k < len(inputs) else gen(choices)
        t_in = time.perf_counter()
        signal.setitimer(signal.ITIMER_REAL, limit_s)
        try:
            counts[fn(data)] += 1
        except Hang:
            counts["hangs"] += 1
            _keep(name, "hang", data, "over the time limit")
        except BaseException as exc:  # noqa: BLE001 - what the fuzzing is looking for
            counts["tracebacks"] += 1
            kind = f"{type(exc).__name__} at {traceback.extract_tb(exc.__traceback__)[-1].name}"
            if kind not in kinds:
                kinds[kind] = _keep(name, f"tb{len(kinds)}", data, traceback.format_exc())
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        slowest = max(slowest, time.perf_counter() - t_in)
    wall = time.perf_counter() - t0
    return {"target": name, "inputs": n, **counts, "wall_s": round(wall, 2),
            "per_s": round(n / wall, 1) if wall > 0 else None, "slowest_s": round(slowest, 4),
            "traceback_kinds": kinds}


def _keep(name: str, tag: str, data, text: str) -> str:
    OUT.mkdir(parents=True, exist_ok=True)
    base = OUT / f"{name}-{tag}"
    raw = data if isinstance(data, bytes) else str(data).encode("utf-8", "surrogatepass")
    base.with_suffix(".in").write_bytes(raw)
    base.with_suffix(".txt").write_text(text)
    return str(base.with_suffix(".in"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=100_000, help="inputs per target")
    ap.add_argument("--targets", default="", help="comma-separated (default: all)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limit-s", type=float, default=10.0, help="time limit per input")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    from tests.reliability.targets import GENERATORS

    names = [t for t in args.targets.split(",") if t] or list(GENERATORS)
    unknown = sorted(set(names) - set(GENERATORS))
    if unknown:
        ap.error(f"unknown targets {unknown}; known: {', '.join(GENERATORS)}")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [pool.submit(run_target, n, args.n, args.seed, args.limit_s) for n in names]
        rows = []
        for f in futures:
            r = f.result()
            rows.append(r)
            print(f"{r['target']:18s} {r['inputs']:>8d} inputs  {r['ok']:>7d} ok  "
                  f"{r['refused']:>7d} refused  {r['tracebacks']:>3d} tracebacks  "
                  f"{r['hangs']:>3d} hangs  {r['wall_s']:>8.1f} s  {r['per_s']:>8.1f}/s  "
                  f"slowest {r['slowest_s']:.3f} s", flush=True)
            for kind, where in r["traceback_kinds"].items():
                print(f"    {kind}: {where}")
    total = {"inputs": sum(r["inputs"] for r in rows),
             "tracebacks": sum(r["tracebacks"] for r in rows),
             "hangs": sum(r["hangs"] for r in rows),
             "wall_s": round(time.perf_counter() - t0, 1)}
    print(f"total: {total['inputs']} inputs, {total['tracebacks']} tracebacks, "
          f"{total['hangs']} hangs, {total['wall_s']} s")
    if args.json:
        Path(args.json).write_text(json.dumps({"targets": rows, "total": total}, indent=1))
    return 1 if total["tracebacks"] or total["hangs"] else 0


if __name__ == "__main__":
    sys.exit(main())
