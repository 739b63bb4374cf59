"""Benchmark of the collocation method (docs/planner.md, "Collocation"):

- three-link (default reading) and three-link-same-sense: energy of the
  result in the inverse-dynamics evaluator, the NLP's own figure and the
  exact evaluation's ratio to it, motion time, wall; baseline Powell C2 from the plain cubic, run in
  the same process (energy and wall ratios);
- v15-pick-place: closed-loop model energy, admissibility, peak current and
  wall, the polish's evaluations in the local process pool with 1 and with 2
  workers in alternating rounds (the speed-up; the result must not depend on
  the workers), against the MDP (mdp-time with 3 stages and 5 points, then
  mdp-phase, 2 workers) run in the same rounds (energy and wall ratios);
- v15-pick-place-improved-friction: the same, against the MDP (mdp-time with
  3 stages and 5 points, then mdp-phase) run here on the same model
  (``--mdp`` only: it takes minutes).

Medians of ``--runs`` (default 3). Usage:

    .venv/bin/python benchmarks/bench_collocation.py [--runs 3] [--skip-v15] [--mdp]
        [--skip-three-link] [--skip-powell] [--skip-improved-friction] [--convergence]
        [--workers 1,2] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.collocation import Collocation  # noqa: E402
from planner.evaluation import Evaluator  # noqa: E402
from planner.problem import load_problem  # noqa: E402


def _run(problem, workers: int | None):
    """Collocation on the problem, its polish's evaluations in a local pool of
    ``workers`` (None: in this process)."""
    if workers is None:
        return Collocation().run(problem, evaluator=Evaluator(problem))
    from planner.parallel import open_executor

    with open_executor("local", workers, None, problem) as executor:
        return Collocation().run(problem, evaluator=Evaluator(problem, executor=executor))


def _collocation(name: str, runs: int, workers: int | None = None) -> dict:
    rows = []
    for _ in range(runs):
        problem = load_problem(name)
        try:
            t0 = time.perf_counter()
            r = _run(problem, workers)
            wall = time.perf_counter() - t0
            # the existing evaluator, fresh: the problem's own model
            check = load_problem(name).evaluate(r.trajectory)
        finally:
            problem.close()
        rows.append({"energy_J": check.result.energy_J, "admissible": check.admissible,
                     "peak": check.result.peak, "limit": check.result.limit,
                     "open_loop_energy_J": r.open_loop_energy_J,
                     "exact_open_loop_energy_J": r.exact_open_loop_energy_J,
                     "workers": workers,
                     "duration_s": r.trajectory.duration, "wall_s": wall,
                     "mesh_points": r.solver["mesh_points"],
                     "iterations": r.solver["iterations"], "evaluations": r.evaluations,
                     "stopped": r.stopped,
                     "refinements": [(f["intervals"], f["eps"], f["energy_J"],
                                      f["evaluated_energy_J"], f["status"])
                                     for f in r.refinements]})
        print(f"  {name}: {rows[-1]['energy_J']:.2f} J (NLP {r.open_loop_energy_J}), "
              f"T {r.trajectory.duration:.2f} s, {wall:.1f} s wall, {r.stopped}",
              file=sys.stderr, flush=True)
    med = {k: statistics.median(row[k] for row in rows)
           for k in ("energy_J", "wall_s", "duration_s", "peak")}
    ratios = [row["exact_open_loop_energy_J"] / row["open_loop_energy_J"] for row in rows
              if row["open_loop_energy_J"] and row["exact_open_loop_energy_J"]]
    med["exact_over_nlp"] = statistics.median(ratios) if ratios else None
    med["all_admissible"] = all(row["admissible"] for row in rows)
    return {"median": med, "runs": rows}


def _convergence(name: str, mesh: int = 8, max_mesh: int = 128) -> list:
    """One refinement chain without the 0.1 % stop: the optimum against mesh size."""
    problem = load_problem(name)
    try:
        t0 = time.perf_counter()
        r = Collocation(mesh=mesh, max_mesh=max_mesh, rel_tol=0.0).run(problem)
        rows = [{k: f[k] for k in ("intervals", "eps", "energy_J", "evaluated_energy_J",
                                   "duration_s", "status", "iterations", "solve_s")}
                for f in r.refinements]
        print(f"  convergence {name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        return rows
    finally:
        problem.close()


def _powell(name: str) -> dict:
    from planner.optimizer import Powell

    problem = load_problem(name)
    try:
        t0 = time.perf_counter()
        r = Powell().run(problem, representation="c2")
        return {"energy_J": r.best.result.energy_J, "evaluations": r.evaluations,
                "wall_s": time.perf_counter() - t0}
    finally:
        problem.close()


def _mdp(name: str) -> dict:
    from planner.methods import make_method
    from planner.parallel import open_executor

    problem = load_problem(name)
    try:
        t0 = time.perf_counter()
        with open_executor("local", 2, None, problem) as executor:
            ev = Evaluator(problem, executor=executor)
            r = make_method("mdp-time+phase", stages="3", points="5").run(problem, evaluator=ev)
        return {"energy_J": r.best.result.energy_J, "admissible": r.best.admissible,
                "evaluations": r.evaluations, "wall_s": time.perf_counter() - t0}
    finally:
        problem.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--skip-v15", action="store_true")
    ap.add_argument("--skip-three-link", action="store_true")
    ap.add_argument("--skip-powell", action="store_true")
    ap.add_argument("--skip-improved-friction", action="store_true")
    ap.add_argument("--mdp", action="store_true",
                    help="also run the MDP on the improved-friction model (minutes)")
    ap.add_argument("--convergence", action="store_true",
                    help="also the three-link convergence study (8 .. 128 intervals)")
    ap.add_argument("--workers", default="1,2",
                    help="v15-pick-place: the pool sizes compared, comma-separated")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    out = {"runs": args.runs}
    # issue 32: the three-link optimum no worse than an independent solve's 126.9 J under the
    # same limits (the supply voltage, the step rule), priced within 1 %; the same-sense arm
    # has no target under them (its earlier 105 J was on the model without the voltage)
    arms = () if args.skip_three_link else (("three-link", 126.9),
                                            ("three-link-same-sense", None))
    for name, target in arms:
        res = _collocation(name, args.runs)
        res["target_J"] = target
        priced = abs(res["median"]["exact_over_nlp"] - 1.0) <= 0.01
        res["met"] = None if target is None else (
            res["median"]["energy_J"] <= target and res["median"]["wall_s"] <= 20.0 and priced)
        if not args.skip_powell:
            res["baseline_powell_c2"] = p = _powell(name)
            res["energy_ratio_to_powell"] = res["median"]["energy_J"] / p["energy_J"]
            res["wall_ratio_to_powell"] = res["median"]["wall_s"] / p["wall_s"]
        if args.convergence:
            res["convergence"] = _convergence(name)
        out[name] = res
    if not args.skip_v15:
        name = "v15-pick-place"
        counts = [int(w) for w in args.workers.split(",")]
        by_workers = {w: [] for w in counts}
        mdp = []
        for _ in range(args.runs):          # rounds taking turns: the machine drifts
            for w in counts:
                by_workers[w].append(_collocation(name, 1, w)["runs"][0])
            mdp.append(_mdp(name))
        res = {str(w): {"median_wall_s": statistics.median(r["wall_s"] for r in rows),
                        "median_energy_J": statistics.median(r["energy_J"] for r in rows),
                        "runs": rows} for w, rows in by_workers.items()}
        res["baseline_mdp_time_phase"] = {
            "median_wall_s": statistics.median(m["wall_s"] for m in mdp),
            "median_energy_J": statistics.median(m["energy_J"] for m in mdp), "runs": mdp}
        if len(counts) > 1:
            res["speed_up"] = (res[str(counts[0])]["median_wall_s"]
                               / res[str(counts[-1])]["median_wall_s"])
        top = res[str(counts[-1])]
        res["energy_ratio_to_mdp"] = (top["median_energy_J"]
                                      / res["baseline_mdp_time_phase"]["median_energy_J"])
        res["wall_ratio_to_mdp"] = (top["median_wall_s"]
                                    / res["baseline_mdp_time_phase"]["median_wall_s"])
        # issue 32's targets: at most 470 J in at most 40 s on two cores
        res["met"] = top["median_energy_J"] <= 470.0 and top["median_wall_s"] <= 40.0
        out[name] = res
    if not args.skip_v15 and not args.skip_improved_friction:
        name = "v15-pick-place-improved-friction"
        res = _collocation(name, args.runs)
        if args.mdp:
            res["baseline_mdp"] = m = _mdp(name)
            res["energy_ratio_to_mdp"] = res["median"]["energy_J"] / m["energy_J"]
            res["met"] = res["median"]["energy_J"] < m["energy_J"]
        out[name] = res
    text = json.dumps(out, indent=2)
    if args.json:
        Path(args.json).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
