"""Identification benchmark: one identify-and-replan round on the mismatch
truth (docs/identification.md, "Measured").

    .venv/bin/python benchmarks/bench_identify.py [--repeats 3] [--engine processes|inprocess]
                                                  [--out DIR] [--json FILE]

The report's rows are planned once on the nominal model (quick profile;
planning is deterministic). Then, ``--repeats`` times, each with its own
A/D noise seed: execute the four rows on the mismatch truth, identify the
robot there (``v15 identify``: the excitations in the single-process
runner, the fit), predict every row on the identified model, plan the
phase-space row (and the three-stage row it starts from) on it and execute
it. Reported as medians over the repeats:

- per row, the identified model's energy against the measured one (target:
  within 5 % on every row; before identification the nominal model is
  8-87 % off);
- the replanned phase-space trajectory's measured saving against the initial
  trajectory measured on the same truth (target >= 76 %), next to the
  saving of the phase-space row planned on the nominal model (the baseline
  of the same run);
- the identification's wall time (target <= 60 s on 2 cores), next to the
  wall time of one 20 s execution of the initial trajectory in the
  single-process runner measured in the same run (the ratio).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import finish  # noqa: E402

from planner.validation.execute import execute  # noqa: E402
from planner.validation.plan_rows import plan_rows  # noqa: E402
from planner.validation.report import build_report  # noqa: E402
from v15base.out_folder import default_out  # noqa: E402

TARGET_AGREE_PCT = 5.0
TARGET_SAVING_PCT = 76.0
TARGET_IDENTIFY_S = 60.0
TARGET_REGRET_PCT = 2.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--engine", choices=("processes", "inprocess"), default="processes")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None)
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else default_out("bench-identify")
    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    t0 = time.perf_counter()
    nominal = plan_rows(out / "nominal" / "setpoints", "quick", args.workers, say)
    planning_s = time.perf_counter() - t0
    reps = []
    for k in range(args.repeats):
        folder = out / f"round-{k + 1}"
        shutil.copytree(out / "nominal" / "setpoints", folder / "setpoints")
        base = execute(nominal[0].setpoints, "mismatch", engine="inprocess",
                       record=folder / "baseline-initial.mcap")
        r = build_report(folder, "quick", "mismatch", args.engine, args.workers, True, False,
                         say, identify=True, identify_options={"seed": 100 * (k + 1)})
        rows = r.rows()
        ident = r.identification
        reps.append({
            "rows": {x["trajectory"]: {"model_J": x["model_energy_J"],
                                       "identified_model_J": x["identified_model_energy_J"],
                                       "measured_J": x["measured_energy_J"],
                                       "nominal_vs_measured_pct": x["difference_pct"],
                                       "identified_vs_measured_pct": x["identified_difference_pct"],
                                       "measured_saving_pct": x["measured_reduction_pct"]}
                     for x in rows},
            "identify_wall_s": ident.wall_s, "identify_runs_s": ident.runs_wall_s,
            "regret_pct": r.regret_pct(), "fit_ok": ident.fit_ok,
            "baseline_execution_s": base.wall_s,
            "parameters": ident.as_dict()["parameters"]})
        say(f"round {k + 1}: identify {ident.wall_s:.1f} s, replanned phase saving "
            f"{rows[-1]['measured_reduction_pct']:.1f} %")
    med = statistics.median
    labels = list(reps[0]["rows"])
    summary = {
        "repeats": args.repeats, "engine": args.engine, "planning_nominal_s": round(planning_s, 1),
        "rows": {lab: {key: med([r["rows"][lab][key] for r in reps])
                       for key in reps[0]["rows"][lab]} for lab in labels},
        "identify_wall_s": med([r["identify_wall_s"] for r in reps]),
        "identify_runs_s": med([r["identify_runs_s"] for r in reps]),
        "baseline_execution_s": med([r["baseline_execution_s"] for r in reps]),
        "regret_pct": med([r["regret_pct"] for r in reps]),
        "fit_ok": all(r["fit_ok"] for r in reps),
        "rounds": reps,
    }
    summary["identify_vs_baseline"] = summary["identify_wall_s"] / summary["baseline_execution_s"]
    worst = max(abs(v["identified_vs_measured_pct"]) for v in summary["rows"].values())
    saving = summary["rows"]["phase space, identified model"]["measured_saving_pct"]
    summary["targets"] = {
        "agree_within_5pct": worst <= TARGET_AGREE_PCT, "worst_identified_vs_measured_pct": worst,
        "replanned_saving_ge_76pct": saving >= TARGET_SAVING_PCT, "replanned_saving_pct": saving,
        "nominal_phase_saving_pct": summary["rows"]["phase space"]["measured_saving_pct"],
        "identify_le_60s": summary["identify_wall_s"] <= TARGET_IDENTIFY_S,
        "regret_le_2pct": summary["regret_pct"] <= TARGET_REGRET_PCT}
    print("| row | nominal model (J) | identified model (J) | measured (J) | nominal vs measured (%) "
          "| identified vs measured (%) | measured saving (%) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for lab, v in summary["rows"].items():
        print(f"| {lab} | {v['model_J']:.1f} | {v['identified_model_J']:.1f} | {v['measured_J']:.1f} "
              f"| {v['nominal_vs_measured_pct']:+.1f} | {v['identified_vs_measured_pct']:+.1f} "
              f"| {v['measured_saving_pct']:.1f} |")
    print(f"identification: median {summary['identify_wall_s']:.1f} s (excitation runs "
          f"{summary['identify_runs_s']:.1f} s); one 20 s execution in one process "
          f"{summary['baseline_execution_s']:.2f} s; ratio {summary['identify_vs_baseline']:.1f}")
    print(f"regret of the identified plan: median {summary['regret_pct']:+.2f} % (the fit held in "
          f"every round: {summary['fit_ok']})")
    return finish(summary, args.json)


if __name__ == "__main__":
    raise SystemExit(main())
