"""``v15 demo`` (what ``make demo`` runs): the main job on its built-in
defaults.

Plans the Reis V15 pick and place (20 s, from (0.7853, -0.7853, -0.524) to
(-2.356, -0.7853, -0.524) rad) as the original experiment did - time domain
(three stages, then five), then phase space - executes the initial and the
optimised trajectories on the emulated robot (the four processes in
lockstep: hardware with the plant FMU, CPU_0's sensor servers, CPU_1's file
planner, CPU_2's PI controller), measures each one's energy from the
RTI-600's current-monitor and tachometer channels, prints the comparison
table and writes setpoint files, recordings, plots and the table into one
folder, named at the end. The ``quick`` planning profile keeps it to a few
minutes on two cores (docs/validation.md says what it trims).

Then the loop of a model that the robot does not obey: the same
trajectories executed on the mismatch truth (link 3 of 28.5 kg, the improved
friction model), the robot identified there from excitation runs
(``v15 identify``, checked on a held-out run), the phase-space row planned
again on the identified model and on the truth itself, both executed: the
before/after table and the regret of the identified plan.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from v15base.json_text import json_text
from v15base.out_folder import default_out

__all__ = ["register", "run_demo"]


LOOP_TRUTH = "mismatch"


def run_demo(out=None, profile: str = "quick", engine: str = "processes",
             truth: str = "nominal", workers: int = 2, quiet: bool = False,
             loop_truth: str | None = LOOP_TRUTH):
    """The report on ``truth``; then (``loop_truth`` not None) its
    trajectories on ``loop_truth``, identification there, the phase-space row
    replanned on the identified model: ``report.loop``."""
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from planner.validation.report import build_report, progress_printer

    out = Path(out) if out is not None else default_out("demo")
    say = progress_printer(quiet)
    if say is not None:
        say(f"v15 demo: V15 pick and place, planned and executed on the emulated robot -> {out}/")
    report = build_report(out, profile, truth, engine, workers, False, True, say)
    report.loop = None
    if loop_truth is not None:
        if say is not None:
            say(f"the same trajectories on truth {loop_truth}, then identify and replan")
        report.loop = build_report(out, profile, loop_truth, engine, workers, True, False, say,
                                   identify=True)
    return report


def _cmd(args) -> int:
    t0 = time.perf_counter()
    report = run_demo(args.out, args.profile, args.engine, args.truth, args.workers,
                      quiet=args.quiet or args.json)
    loop = getattr(report, "loop", None)
    if args.json:
        d = report.as_dict()
        if loop is not None:
            d["loop"] = loop.as_dict()
        print(json_text(d))
        return 0
    print()
    print(report.markdown())
    print()
    if loop is not None:
        print(f"On truth {loop.truth}, before and after identifying the robot:")
        print()
        print(loop.markdown())
        print()
    for p in report.plots:
        print(f"plot: {p}")
    print(f"recordings: {Path(report.out_dir) / 'recordings'}/ (v15 export RECORDING reads them)")
    print(f"output folder: {report.out_dir}/  ({time.perf_counter() - t0:.0f} s)")
    sys.stdout.flush()
    return 0


def register(sub) -> None:
    p = sub.add_parser("demo", help="the main job: plan the V15 pick and place, execute it on "
                                    "the emulated robot, measure, report",
                       description=__doc__.split("\n\n")[1].replace("\n", " "))
    p.add_argument("--out", metavar="DIR", help="output folder (default out/demo-<time>/)")
    p.add_argument("--profile", choices=("quick", "reference"), default="quick",
                   help="planning budgets: quick (default, a few minutes) or reference")
    p.add_argument("--engine", choices=("processes", "inprocess"), default="processes",
                   help="execute on the four processes (default) or in one process")
    p.add_argument("--truth", default="nominal", metavar="nominal|mismatch|FILE",
                   help="the plant executed on (default nominal)")
    p.add_argument("--workers", type=int, default=2, help="planning worker processes")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.set_defaults(func=_cmd)
