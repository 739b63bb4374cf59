"""Shared helpers of the benchmark scripts: repeated timing with medians."""

from __future__ import annotations

import json
import statistics
import time
from typing import Callable

__all__ = ["finish", "median_time", "report"]


def median_time(fn: Callable[[], object], runs: int = 7, warmup: int = 1) -> dict:
    """Run fn warmup + runs times; wall-clock seconds of each timed run."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
            "runs": runs}


def report(title: str, results: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps({"benchmark": title, **results}, indent=2))
        return
    print(f"== {title}")
    for key, value in results.items():
        if isinstance(value, dict) and "median_s" in value:
            print(f"  {key:<40} median {value['median_s'] * 1e3:9.2f} ms"
                  f"  (min {value['min_s'] * 1e3:.2f}, max {value['max_s'] * 1e3:.2f}, "
                  f"{value['runs']} runs)")
        else:
            print(f"  {key:<40} {value}")


def finish(summary: dict, json_path: str | None) -> int:
    """Print the targets line, write the summary as JSON when asked; exit status 0."""
    print("targets:", json.dumps(summary["targets"]))
    if json_path:
        from pathlib import Path

        Path(json_path).write_text(json.dumps(summary, indent=1))
    return 0
