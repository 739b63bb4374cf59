"""Planner benchmark: the cost of one energy evaluation, and full Powell runs.

    .venv/bin/python benchmarks/bench_planner.py [--runs 25] [--no-powell] [--json FILE]

Timings (medians over ``--runs``, each with a baseline measured in the same
run, so that the ratio does not depend on the machine):

- one inverse-dynamics evaluation of the three-link problem (target 2 ms);
  baseline: the same evaluation with one pinocchio RNEA call per sample
  (the unbatched way);
- one closed-loop evaluation of the 20 s V15 move (target 100 ms), the
  problem's own evaluate (the compiled closed loop when it can be built);
  baseline: the bare plant FMU stepped over the same 2000 periods with
  constant inputs through the Python wrapper (the plant's own cost plus one
  wrapper call per period). Also timed: the reference Python loop
  (station.direct_loop.direct_closed_loop with compiled=False) on the same
  setpoints, whose energy must equal the evaluation's bit for bit.

Powell runs (knot refinement, the problems' own tolerances): three-link with
the C1 cubic, C2 cubic and quartic, and v15-pick-place (C2): initial and
final energy, evaluations, wall time.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import median_time as _median_time  # noqa: E402
from station import direct_loop  # noqa: E402
from planner.optimizer import Powell  # noqa: E402
from planner.problem import load_problem, parse_problem  # noqa: E402

TARGET_ID_S = 2e-3
TARGET_CL_S = 100e-3


def median_time(fn, runs: int) -> float:
    """Median wall time of fn over runs (after one warm-up run)."""
    return _median_time(fn, runs=runs, warmup=1)["median_s"]


def bench_inverse(runs: int) -> dict:
    problem = load_problem("three-link")
    traj = problem.initial_time_domain()
    model = problem.energy_model()

    def unbatched():
        from planner.trajectory import integration_samples

        s = integration_samples(traj, model.samples)
        m, d = model.arm.model, model.arm.data
        tau = np.array([pin.rnea(m, d, s.q[k], s.qd[k], s.qdd[k]) for k in range(s.t.size)])
        model.drives.run(s.t, s.qd, s.qdd, tau)

    # the problem's evaluator path has no cache: problem.evaluate runs the model
    t = median_time(lambda: problem.evaluate(traj), runs)
    base = median_time(unbatched, runs)
    return {"what": "three-link inverse-dynamics evaluation", "median_s": t,
            "baseline": "per-sample pinocchio RNEA", "baseline_median_s": base,
            "ratio": t / base, "target_s": TARGET_ID_S, "meets_target": t <= TARGET_ID_S,
            "samples": model.samples}


def bench_closed_loop(runs: int) -> dict:
    problem = load_problem("v15-pick-place")
    traj = problem.initial_time_domain()
    model = problem.energy_model()
    rows = model.cycle_setpoints(traj)
    plant = model.plant

    def bare_fmu():
        plant.reset(q_start=rows[0])
        plant.set_inputs(servo_voltage=(0.0, 0.0, 0.0), servo_enable=True)
        for _ in range(rows.shape[0]):
            plant.step(model.period)
        plant.outputs()

    def python_loop():
        return model.run_setpoints(rows, compiled=False)

    t = median_time(lambda: problem.evaluate(traj), runs)
    base = median_time(bare_fmu, runs)
    t_py = median_time(python_loop, max(5, runs // 4))
    evaluation = problem.evaluate(traj)
    energy = evaluation.cost
    run = python_loop()
    identical = evaluation.result.energy_J == float(run.energy_total[-1] - run.energy_total[0])
    if not identical:
        raise SystemExit("the closed-loop evaluation differs from the reference Python loop")
    problem.close()
    # informative: the documented plant_step option (FMU internal step 2 ms)
    coarse = parse_problem(problem.text.replace('period = 0.01 ',
                                                'period = 0.01\nplant_step = 2.0e-3 '),
                           "v15-pick-place (plant_step 2 ms)")
    t2 = median_time(lambda: coarse.evaluate(traj), max(5, runs // 4))
    energy2 = coarse.evaluate(traj).cost
    coarse.close()
    return {"what": "V15 closed-loop evaluation, 20 s move", "median_s": t,
            "baseline": "bare FMU, same 2000 periods", "baseline_median_s": base,
            "ratio": t / base, "target_s": TARGET_CL_S, "meets_target": t <= TARGET_CL_S,
            "cycles": int(rows.shape[0]),
            "loop": "compiled" if direct_loop.available() else "python",
            "python_loop_median_s": t_py, "energy_J": evaluation.result.energy_J,
            "energy_equals_python_loop": identical,
            "plant_step_2ms_median_s": t2,
            "plant_step_2ms_energy_change": energy2 / energy - 1.0}


def powell_run(name: str, kind: str, max_evaluations: int | None) -> dict:
    problem = load_problem(name)
    try:
        r = Powell(max_evaluations=max_evaluations).run(problem, representation=kind)
    finally:
        problem.close()
    s = r.summary()
    return {k: s[k] for k in ("problem", "representation", "initial_energy_J", "energy_J",
                              "cost", "duration_s", "evaluations", "wall_s", "admissible",
                              "stopped", "levels")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=25)
    ap.add_argument("--no-powell", action="store_true")
    ap.add_argument("--powell-max-evaluations", type=int, default=None)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    out = {"timings": [bench_inverse(args.runs), bench_closed_loop(args.runs)], "powell": []}
    for t in out["timings"]:
        print(f"{t['what']}: median {t['median_s'] * 1e3:.3f} ms over {args.runs} runs "
              f"(target {t['target_s'] * 1e3:g} ms: {'met' if t['meets_target'] else 'NOT met'}); "
              f"baseline {t['baseline']}: {t['baseline_median_s'] * 1e3:.3f} ms, "
              f"ratio {t['ratio']:.3f}", flush=True)
        if "python_loop_median_s" in t:
            print(f"  loop: {t['loop']}; reference Python loop: median "
                  f"{t['python_loop_median_s'] * 1e3:.3f} ms, energy {t['energy_J']:.6f} J "
                  f"({'identical' if t['energy_equals_python_loop'] else 'DIFFERENT'})",
                  flush=True)
        if "plant_step_2ms_median_s" in t:
            print(f"  with plant_step = 2 ms: median {t['plant_step_2ms_median_s'] * 1e3:.3f} ms,"
                  f" energy changes by {t['plant_step_2ms_energy_change'] * 100:+.4f} %",
                  flush=True)
    if not args.no_powell:
        for name, kind in (("three-link", "c1"), ("three-link", "c2"),
                           ("three-link", "quartic"), ("v15-pick-place", "c2")):
            r = powell_run(name, kind, args.powell_max_evaluations)
            out["powell"].append(r)
            print(f"powell {name} {kind}: energy {r['initial_energy_J']:.2f} -> "
                  f"{r['energy_J']:.2f} J, T = {r['duration_s']:.3f} s, {r['evaluations']} "
                  f"evaluations, {r['wall_s']:.1f} s wall ({r['stopped']})", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
