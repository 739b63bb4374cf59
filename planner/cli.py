"""``v15 evaluate`` and ``v15 plan``: the planner's command line.

- ``v15 evaluate PROBLEM [--representation time|phase] [--json]``: the cost of
  the problem's initial trajectory (one evaluation);
- ``v15 plan PROBLEM --method powell [--representation c1|c2|quartic]
  [--out SETPOINTS] [--json]``: optimise and optionally write the setpoint
  file; a progress line goes to stderr every few seconds.

PROBLEM is a built-in problem name (see ``v15 plan --help``) or a TOML file.
"""

from __future__ import annotations

import datetime as _dt
import json
import shlex
import sys
import time

from planner.optimizer import METHODS
from planner.splines import KINDS

__all__ = ["register"]


def _problem(args):
    from planner.problem import load_problem

    return load_problem(args.problem)


def _print_human(d: dict) -> None:
    for k, v in d.items():
        if isinstance(v, float):
            v = f"{v:.6g}"
        elif isinstance(v, list):
            continue
        print(f"{k:>18}: {v}")


def _evaluate(args) -> int:
    problem = _problem(args)
    try:
        if args.representation == "phase":
            traj = problem.initial_phase()
            rep = "phase"
        else:
            traj = problem.initial_time_domain()
            rep = problem.representation
        ev = problem.evaluate(traj)
    finally:
        problem.close()
    out = ev.summary()
    out["evaluations"] = 1
    out["problem"] = problem.name
    out["representation"] = rep
    if ev.reason:
        out["reason"] = ev.reason
    if args.json:
        print(json.dumps(out))
    else:
        _print_human(out)
    return 0


class ProgressLine:
    """Prints the evaluation count and best cost to a stream every ``every_s``."""

    def __init__(self, label: str, stream=None, every_s: float = 5.0) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.every_s = every_s
        self._next = time.perf_counter() + every_s

    def __call__(self, evaluator) -> None:
        now = time.perf_counter()
        if now < self._next:
            return
        self._next = now + self.every_s
        best = evaluator.best[0].cost if evaluator.best else float("nan")
        traj = evaluator.best[1] if evaluator.best else None
        knots = getattr(getattr(traj, "spline", None), "n_interior", None)
        where = f", best with {knots} interior knots" if knots is not None else ""
        print(f"{self.label}: {evaluator.evaluations} evaluations, best cost {best:.6g}"
              f"{where}, {evaluator.wall_s:.1f} s", file=self.stream, flush=True)


def _plan(args) -> int:
    from planner.evaluation import Evaluator
    from planner.setpoint_file import write_setpoints

    problem = _problem(args)
    rep = args.representation or problem.representation
    method = METHODS[args.method](max_evaluations=args.max_evaluations)
    progress = None if args.quiet else ProgressLine(f"plan {problem.name} {args.method} {rep}")
    evaluator = Evaluator(problem, on_evaluation=progress)
    try:
        result = method.run(problem, representation=rep, evaluator=evaluator)
    finally:
        problem.close()
    out = result.summary()
    out["setpoints"] = None
    if args.out:
        period = problem.energy.period
        sp = result.trajectory.setpoints(period)
        header = {
            "robot": problem.robot_name,
            "period_s": period,
            "energy_estimate_J": result.best.result.energy_J,
            "cost": result.best.cost,
            "duration_s": result.trajectory.duration,
            "admissible": result.best.admissible,
            "energy_model": problem.energy.model,
            "representation": rep,
            "method": args.method,
            "evaluations": result.evaluations,
            "created_by": "v15 " + " ".join(shlex.quote(a) for a in sys.argv[1:])
            if sys.argv and sys.argv[0].endswith("v15") else "v15 plan " + args.problem,
            "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "problem": problem.header(),
        }
        write_setpoints(args.out, sp.t, sp.q, sp.qd, header)
        out["setpoints"] = str(args.out)
    if args.json:
        print(json.dumps(out))
    else:
        _print_human(out)
    return 0


def register(sub) -> None:
    from planner.problem import builtin_problems

    names = ", ".join(builtin_problems())
    ev = sub.add_parser(
        "evaluate", help="cost of a planning problem's initial trajectory",
        description=f"Evaluate a problem's initial trajectory. Built-in problems: {names}.")
    ev.add_argument("problem", metavar="PROBLEM", help="built-in problem name or TOML file")
    ev.add_argument("--representation", choices=("time", "phase"), default="time",
                    help="initial knots (time, default) or control vertices (phase)")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.set_defaults(func=_evaluate)

    pl = sub.add_parser(
        "plan", help="optimise a planning problem's trajectory",
        description=f"Optimise a problem. Built-in problems: {names}.")
    pl.add_argument("problem", metavar="PROBLEM", help="built-in problem name or TOML file")
    pl.add_argument("--method", choices=sorted(METHODS), required=True)
    pl.add_argument("--representation", choices=KINDS, default=None,
                    help="time-domain spline (default: the problem's)")
    pl.add_argument("--out", metavar="SETPOINTS", help="write the setpoint file here")
    pl.add_argument("--max-evaluations", type=int, default=None, metavar="N",
                    help="cap on energy evaluations (default: the problem's)")
    pl.add_argument("--quiet", action="store_true", help="no progress line on stderr")
    pl.add_argument("--json", action="store_true", help="print one JSON object")
    pl.set_defaults(func=_plan)
