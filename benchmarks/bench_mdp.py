"""MDP benchmark: the reference runs of planner.md and the parallel speed-up.

    .venv/bin/python benchmarks/bench_mdp.py [--runs 3] [--workers 2] [--skip-sequences]
                                             [--skip-speedup] [--json FILE]

Runs (energy, evaluations, wall time each):

- three-link, mdp-time from the plain cubic over 10 s (5 stages, 3 points per
  joint spaced 0.2 rad, 9 terminal points spaced 1 s, spacing halved);
- three-link, mdp-phase from planner.md's control vertices (3 points per
  stage, delta = 0.1, spacing / 5); then with every joint on its own time
  (``timing="own"``, budget 702 evaluations) on three-link and on the
  same-sense variant (the published run: 237 -> 135 J in 702);
- v15-pick-place: three-stage mdp-time (5 points per joint, 125 per stage,
  0.2 rad), then five stages inserted (3 points per joint, 27 per stage),
  then mdp-phase started from the three-stage result; target: the whole
  sequence in <= 2 minutes. One evaluator (one cache) for the sequence.

Speed-up: one MDP pass (v15-pick-place three-stage: 125 closed-loop
evaluations; three-link: 1647 inverse-dynamics evaluations), each from a
fresh evaluator, in this process (the baseline) and on local process pools
of 1 and 2 workers; medians over ``--runs``, ratios baseline / pool.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.evaluation import Evaluator  # noqa: E402
from planner.mdp_phase import MdpPhase  # noqa: E402
from planner.mdp_time import MdpTime  # noqa: E402
from planner.parallel import open_executor  # noqa: E402
from planner.problem import load_problem  # noqa: E402

TARGET_SEQUENCE_S = 120.0


def _row(label, r, wall=None) -> dict:
    return {"run": label, "initial_energy_J": r.initial.result.energy_J,
            "energy_J": r.best.result.energy_J, "cost": r.best.cost,
            "admissible": r.best.admissible, "duration_s": r.trajectory.duration,
            "evaluations": r.evaluations, "passes": len(r.passes),
            "wall_s": r.wall_s if wall is None else wall, "stopped": r.stopped}


def _print(row) -> None:
    print(f"{row['run']}: energy {row['initial_energy_J']:.2f} -> {row['energy_J']:.2f} J "
          f"({'admissible' if row['admissible'] else 'INADMISSIBLE'}), T = "
          f"{row['duration_s']:.3f} s, {row['evaluations']} evaluations, {row['passes']} passes, "
          f"{row['wall_s']:.1f} s wall ({row['stopped']})", flush=True)


def three_link_runs(workers) -> list[dict]:
    problem = load_problem("three-link")
    rows = []
    with open_executor("local", workers, problem=problem) as ex:
        r = MdpTime(stages=5, points=3, spacing=0.2, terminal_points=9,
                    terminal_spacing=1.0).run(problem, evaluator=Evaluator(problem, executor=ex))
        rows.append(_row("three-link mdp-time", r))
        _print(rows[-1])
        r = MdpPhase(points=3, spacing=0.1, tighten=5).run(
            problem, evaluator=Evaluator(problem, executor=ex))
        rows.append(_row("three-link mdp-phase", r))
        _print(rows[-1])
    # phase-space fidelity (docs/planner.md): joints on their own time, budget 702
    for name in ("three-link", "three-link-same-sense"):
        p = load_problem(name)
        with open_executor("local", workers, problem=p) as ex:
            r = MdpPhase(points=3, spacing=0.1, tighten=5, timing="own",
                         max_evaluations=702).run(p, evaluator=Evaluator(p, executor=ex))
        rows.append(_row(f"{name} mdp-phase, own timing", r))
        _print(rows[-1])
    return rows


def v15_sequence(workers) -> dict:
    problem = load_problem("v15-pick-place")
    rows = []
    try:
        t_pool = time.perf_counter()
        with open_executor("local", workers, problem=problem) as ex:
            start_s = time.perf_counter() - t_pool
            t0 = time.perf_counter()
            ev = Evaluator(problem, executor=ex)
            r3 = MdpTime(stages=3, points=5, spacing=0.2).run(problem, evaluator=ev)
            rows.append(_row("v15 mdp-time, 3 stages (125 points)", r3))
            _print(rows[-1])
            r5 = MdpTime(stages=5, points=3, spacing=0.2).run(problem, evaluator=ev,
                                                              initial=r3.trajectory)
            rows.append(_row("v15 mdp-time, 5 stages inserted (27 points)", r5))
            _print(rows[-1])
            rp = MdpPhase(points=3, spacing=0.1, tighten=5).run(problem, evaluator=ev,
                                                                initial=r3.trajectory)
            rows.append(_row("v15 mdp-phase from the 3-stage result", rp))
            _print(rows[-1])
            total = time.perf_counter() - t0
    finally:
        problem.close()
    out = {"runs": rows, "sequence_wall_s": total, "pool_start_s": start_s,
           "sequence_evaluations": ev.evaluations, "target_s": TARGET_SEQUENCE_S,
           "meets_target": total <= TARGET_SEQUENCE_S,
           "phase_vertices": rp.grid[0]["final_vertices"],
           "phase_start_vertices": rp.grid[0]["initial_vertices"]}
    print(f"v15 sequence: {ev.evaluations} evaluations, {total:.1f} s wall "
          f"(target {TARGET_SEQUENCE_S:.0f} s: {'met' if out['meets_target'] else 'NOT met'}); "
          f"pool start {start_s:.1f} s", flush=True)
    return out


def _one_pass(problem, executor, method) -> float:
    ev = Evaluator(problem, executor=executor)
    t0 = time.perf_counter()
    method.run(problem, evaluator=ev)
    return time.perf_counter() - t0


def speedup(name: str, method_factory, runs: int) -> dict:
    problem = load_problem(name)
    try:
        out = {"problem": name}
        base = [_one_pass(problem, None, method_factory()) for _ in range(runs)]
        out["in_process_median_s"] = statistics.median(base)
        for n in (1, 2):
            with open_executor("local", n, problem=problem) as ex:
                _one_pass(problem, ex, method_factory())        # warm-up: workers built
                times = [_one_pass(problem, ex, method_factory()) for _ in range(runs)]
            out[f"pool_{n}_median_s"] = statistics.median(times)
            out[f"speedup_{n}"] = out["in_process_median_s"] / out[f"pool_{n}_median_s"]
        out["speedup_2_vs_1"] = out["pool_1_median_s"] / out["pool_2_median_s"]
    finally:
        problem.close()
    print(f"speed-up, one {name} pass: in process {out['in_process_median_s']:.2f} s; "
          f"1 worker {out['pool_1_median_s']:.2f} s (x{out['speedup_1']:.2f}); "
          f"2 workers {out['pool_2_median_s']:.2f} s (x{out['speedup_2']:.2f}; "
          f"x{out['speedup_2_vs_1']:.2f} against 1 worker); medians of {runs}", flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=None, help="pool size of the runs")
    ap.add_argument("--skip-sequences", action="store_true")
    ap.add_argument("--skip-speedup", action="store_true")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    out: dict = {}
    if not args.skip_speedup:
        out["speedup"] = [
            speedup("v15-pick-place", lambda: MdpTime(stages=3, points=5, max_passes=1),
                    args.runs),
            speedup("three-link", lambda: MdpTime(stages=5, points=3, max_passes=1),
                    args.runs),
        ]
    if not args.skip_sequences:
        out["three_link"] = three_link_runs(args.workers)
        out["v15"] = v15_sequence(args.workers)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
