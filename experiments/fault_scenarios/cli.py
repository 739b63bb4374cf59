"""``v15 faults [NAME...]``: run fault scenarios (the catalogue, or files),
each on the four processes in lockstep, and report detection, safe state,
motion afterwards and recording losses; every recording is kept.

Exit status 0 when every scenario passed, 1 otherwise, 2 for bad input (an
unknown name, a malformed scenario file: nothing runs)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from v15base.child_process import die_with_parent
from v15base.errors import UserError
from v15base.json_text import json_text
from v15base.out_folder import default_out

__all__ = ["faults_table", "register"]


def _num(x, scale=1.0, fmt="{:.3g}") -> str:
    return "-" if x is None else fmt.format(x * scale)


def faults_table(rows: list[dict]) -> str:
    """The faults table as Markdown."""
    out = ["| scenario | passed | detected | detection (ms) | safe state (ms) | "
           "motion after (mrad) | records lost |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        out.append(f"| {r['name']} | {'yes' if r['passed'] else 'NO'} | "
                   f"{'yes' if r['detected'] else 'no'} | {_num(r['detection_ms'], fmt='{:g}')} | "
                   f"{_num(r['safe_state_ms'], fmt='{:g}')} | "
                   f"{_num(r['motion_after_rad'], 1000.0, '{:.4f}')} | "
                   f"{'-' if r['records_lost'] is None else r['records_lost']} |")
    return "\n".join(out)


def _check_runs(scenarios, out: Path) -> None:
    """Every scenario's run prepared as it will be (its setpoint file read and
    checked, its planner built) before any runs: a scenario that cannot load
    is bad input (exit 2), not a failed scenario."""
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from experiments.fault_scenarios.runner import run_config
    from station.run import prepare

    for s in scenarios:
        try:
            out.mkdir(parents=True, exist_ok=True)
            prepare(run_config(s, out))
        except UserError as exc:
            raise UserError(f"scenario {s.name}: {exc}") from None
        except OSError as exc:
            raise UserError(f"scenario {s.name}: {out}: {exc.strerror}") from None


def _one(scenario, out: Path) -> dict:
    """One scenario's result (in a worker process of ``--jobs``, or here)."""
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from experiments.fault_scenarios.runner import ScenarioResult, run_scenario

    try:
        return run_scenario(scenario, out).as_dict()
    except UserError as exc:          # the run could not be made: say so, go on
        return ScenarioResult(scenario, None, [], str(out / f"{scenario.name}.mcap"), 0.0,
                              error=str(exc)).as_dict()


def _run(args) -> int:
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from experiments.fault_scenarios.scenario import catalogue_names, find_scenarios

    if args.list:
        # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
        from experiments.fault_scenarios.scenario import CATALOGUE, load_scenario

        for name in catalogue_names():
            s = load_scenario(CATALOGUE / f"{name}.toml")
            print(f"{name:24s} {s.description}")
        return 0
    scenarios = find_scenarios(args.names)
    out = Path(args.out) if args.out else default_out("faults")
    kept = [s.name for s in scenarios if (out / f"{s.name}.mcap").exists()]
    if kept:
        raise UserError(f"{out}: already holds the recordings of {', '.join(kept)}; choose "
                        "another --out (nothing recorded is overwritten)")
    _check_runs(scenarios, out)
    show = not args.json and not args.quiet
    if isinstance(args.jobs, bool) or not isinstance(args.jobs, int) or not 1 <= args.jobs <= 16:
        raise UserError(f"--jobs {args.jobs!r}: a number of scenarios at a time in 1..16")
    jobs = min(args.jobs, len(scenarios))
    pool = None
    if jobs > 1:
        # each scenario is a whole run of its own (its ports, its recording) in
        # a worker process: the runs are lockstep, so their results do not
        # depend on how many share the machine. A worker dies with `v15 faults`
        # (killed, even by SIGKILL), its run's processes with it.
        pool = ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=die_with_parent)
        futures = [pool.submit(_one, s, out) for s in scenarios]
    results = []
    try:
        for k, s in enumerate(scenarios):
            if show:
                print(f"[{k + 1}/{len(scenarios)}] {s.name}: {s.description}", file=sys.stderr,
                      flush=True)
            d = _one(s, out) if pool is None else futures[k].result()
            results.append(d)
            if show:
                verdict = "passed" if d["passed"] else "FAILED"
                print(f"    {verdict}: detection {d['detection_ms']} ms, safe state "
                      f"{d['safe_state_ms']} ms, motion after {d['motion_after_rad']} rad "
                      f"({d['wall_s']:.1f} s)", file=sys.stderr, flush=True)
                for c in d["checks"]:
                    if not c["passed"]:
                        print(f"      failed {c['name']}: {c['detail']}", file=sys.stderr)
                if d["error"]:
                    print(f"      error: {d['error']}", file=sys.stderr)
    finally:
        if pool is not None:
            # on an error too: no scenario is left waiting, the running ones end
            pool.shutdown(cancel_futures=True)
    (out / "faults.json").write_text(json_text({"scenarios": results}, indent=1))
    table = faults_table(results)
    (out / "faults.md").write_text(table + "\n")
    if args.json:
        print(json_text({"scenarios": results, "recordings": str(out)}))
    else:
        print(table)
        print(f"\nrecordings and results: {out}/")
    return 0 if all(r["passed"] for r in results) else 1


def register(sub) -> None:
    p = sub.add_parser("faults", help="run fault-injection scenarios on the four processes",
                       description="Run fault scenarios (default: the whole catalogue) in "
                                   "multi-process lockstep runs; report detection and safe-state "
                                   "times, motion afterwards, recording losses. "
                                   "docs/fault_scenarios.md.")
    p.add_argument("names", nargs="*", metavar="NAME",
                   help="catalogue scenario or scenario file (.toml); default: all of the catalogue")
    p.add_argument("--out", metavar="DIR", help="folder of the recordings and results "
                                               "(default out/faults-<time>/)")
    p.add_argument("--list", action="store_true", help="list the catalogue and exit")
    p.add_argument("--jobs", type=int, default=3 if (os.cpu_count() or 1) > 1 else 1,
                   metavar="N", help="scenarios run at a time, each in a process of its own "
                                     "(default: 3, or 1 on a one-core machine)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true",
                   help='print {"scenarios": [...]} (one object per scenario)')
    p.set_defaults(func=_run)
