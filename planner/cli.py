"""``v15 evaluate``, ``v15 plan`` and ``v15 study``: the planner's command line.

- ``v15 evaluate PROBLEM [--representation time|phase | --setpoints FILE]
  [--json]``: the cost of the problem's initial trajectory, or of a setpoint
  file in the problem's model (one evaluation);
- ``v15 plan PROBLEM --method METHOD [--representation c1|c2|quartic]
  [--workers N] [--executor local|dask|serial --scheduler ADDRESS]
  [--out SETPOINTS] [--plot DIR] [--json]``: optimise and optionally write
  the setpoint file and figures; a progress line goes to stderr every few
  seconds. METHOD: powell, mdp-time, mdp-phase, mdp-time+phase, mdp+powell,
  dp, annealing, genetic, dual-annealing, collocation (:mod:`planner.methods`;
  collocation takes ``--warm-start SETPOINTS``);
- ``v15 study random-starts PROBLEM [--n 100] [--methods powell,mdp-time,mdp+powell]
  [--json] [--plot DIR]``: planner.md's random-start study.

PROBLEM is a built-in problem name (see ``v15 plan --help``) or a TOML file.
"""

from __future__ import annotations

import contextlib
import shlex
import sys
import time
from pathlib import Path

from planner.names import EXECUTORS, KINDS, METHOD_NAMES, builtin_problems, wants_pool
from v15base.errors import UserError
from v15base.json_text import json_text

__all__ = ["register"]


def _problem(args):
    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from planner.problem import load_problem

    return load_problem(args.problem).with_robot(getattr(args, "robot", None))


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
        if args.setpoints is not None:
            # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
            from planner.setpoint_output import read_planned

            traj = read_planned(args.setpoints, problem, samples=True)
            rep = "setpoints"
        elif args.representation == "phase":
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
    out["robot"] = problem.model_robot or problem.robot_name
    if ev.reason:
        out["reason"] = ev.reason
    if args.json:
        print(json_text(out))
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


def _executor(args, problem, parallel: bool):
    """The executor context of the options (None: evaluate in this process)."""

    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from planner.parallel import open_executor

    if args.executor == "serial" or not parallel:
        if args.workers is not None and args.workers < 1:
            raise UserError(f"--workers must be at least 1, got {args.workers}")
        return contextlib.nullcontext(None)
    return open_executor(args.executor, args.workers, args.scheduler, problem)


def _run_with(args, problem, method, parallel, label, representation=None):

    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from concurrent.futures.process import BrokenProcessPool

    from planner.evaluation import Evaluator

    progress = None if args.quiet else ProgressLine(label)
    try:
        with _executor(args, problem, parallel) as executor:
            evaluator = Evaluator(problem, on_evaluation=progress, executor=executor)
            return method.run(problem, representation=representation, evaluator=evaluator)
    except BrokenProcessPool as exc:
        raise UserError(f"the local process pool lost its workers ({exc}); "
                        "try --executor serial") from None


def _plan(args) -> int:
    # deferred: start-up cost (scipy; `v15` builds every command's parser; docs/architecture.md)
    from planner.methods import make_method

    if args.representation is not None and args.method != "powell":
        raise UserError(f"--representation applies to --method powell only; {args.method} "
                        "chooses its own (mdp-time, mdp+powell and the baselines: c2; "
                        "mdp-phase: control vertices)")
    method = make_method(args.method, max_evaluations=args.max_evaluations, stages=args.stages,
                         points=args.points, spacing=args.spacing,
                         terminal_points=args.terminal_points,
                         terminal_spacing=args.terminal_spacing,
                         phase_points=args.phase_points, phase_spacing=args.phase_spacing,
                         tessellation=args.tessellation, axis_device=args.axis_device,
                         seed=args.seed, warm_start=getattr(args, "warm_start", None),
                         phase_timing=args.phase_timing)
    if getattr(args, "warm_start", None) is not None and args.method != "collocation":
        raise UserError(f"--warm-start applies to --method collocation only, not {args.method}")
    if args.out:
        # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
        from v15base.out_folder import output_file

        output_file(args.out, "setpoint file")          # refused before any planning
    problem = _problem(args)
    rep = args.representation or (problem.representation if args.method == "powell" else None)
    parallel = wants_pool(args.method, problem)
    try:
        result = _run_with(args, problem, method, parallel,
                           f"plan {problem.name} {args.method}", rep)
        out = result.summary()
        out["executor"] = args.executor if parallel and args.executor != "serial" else "serial"
        out["workers"] = args.workers
        out["setpoints"] = None
        if args.plot:
            # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
            from planner.plots import plan_figures

            out["figures"] = plan_figures(problem, result, args.plot)
    finally:
        problem.close()
    if args.out:
        # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
        from planner.setpoint_output import write_planned

        created_by = ("v15 " + " ".join(shlex.quote(a) for a in sys.argv[1:])
                      if sys.argv and sys.argv[0].endswith("v15") else "v15 plan " + args.problem)
        write_planned(args.out, problem, result.trajectory, result.best, args.method,
                      result.representation, result.evaluations, created_by)
        out["setpoints"] = str(args.out)
    if args.json:
        print(json_text(out))
    else:
        _print_human(out)
    return 0


def _study(args) -> int:

    # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
    from concurrent.futures.process import BrokenProcessPool

    from planner.study import final_energies, random_start_study

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    problem = _problem(args)
    try:
        with _executor(args, problem, True) as executor:
            summary = random_start_study(problem, args.n, methods, args.seed, executor,
                                         args.max_evaluations)
        if args.plot:
            # deferred: start-up cost (`v15` builds every command's parser; docs/architecture.md)
            from planner.plots import study_figure

            Path(args.plot).mkdir(parents=True, exist_ok=True)
            summary["figures"] = [study_figure(summary, final_energies(summary),
                                               Path(args.plot) / "random_starts.png")]
    except BrokenProcessPool as exc:
        raise UserError(f"the local process pool lost its workers ({exc})") from None
    finally:
        problem.close()
    if args.json:
        print(json_text(summary))
    else:
        for m, st in summary["methods"].items():
            print(f"{m:>12}: energy min {st['min_energy_J']:.6g} median "
                  f"{st['median_energy_J']:.6g} max {st['max_energy_J']:.6g} J, "
                  f"mean {st['mean_evaluations']:.0f} evaluations, "
                  f"{st['admissible']}/{summary['starts']} admissible")
    return 0


def _add_executor_options(p) -> None:
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local pool (default: all cores)")
    p.add_argument("--executor", choices=EXECUTORS, default="local",
                   help="where independent evaluations run: a local process pool "
                        "(default), a Dask cluster (--scheduler), or in this process")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="Dask scheduler address, tcp://host:port (--executor dask)")


def _add_robot_option(p) -> None:
    p.add_argument("--robot", metavar="NAME|FILE", default=None,
                   help="build the energy model on this robot (of robots.toml, or a robot file "
                        "such as v15 identify writes) instead of the problem's")


def register(sub) -> None:
    names = ", ".join(builtin_problems())
    ev = sub.add_parser(
        "evaluate", help="cost of a planning problem's initial trajectory or of a setpoint file",
        description=f"Evaluate a problem's initial trajectory, or a setpoint file (--setpoints) "
                    f"in the problem's model. Built-in problems: {names}.")
    ev.add_argument("problem", metavar="PROBLEM", help="built-in problem name or TOML file")
    ev.add_argument("--representation", choices=("time", "phase"), default="time",
                    help="initial knots (time, default) or control vertices (phase)")
    ev.add_argument("--setpoints", metavar="FILE", default=None,
                    help="evaluate this setpoint file (v15 plan --out) instead, line by line "
                         "(docs/setpoint_files.md)")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    _add_robot_option(ev)
    ev.set_defaults(func=_evaluate)

    pl = sub.add_parser(
        "plan", help="optimise a planning problem's trajectory",
        description=f"Optimise a problem. Built-in problems: {names}.")
    pl.add_argument("problem", metavar="PROBLEM", help="built-in problem name or TOML file")
    pl.add_argument("--method", choices=METHOD_NAMES, required=True)
    pl.add_argument("--representation", choices=KINDS, default=None,
                    help="time-domain spline of --method powell (default: the problem's)")
    pl.add_argument("--out", metavar="SETPOINTS", help="write the setpoint file here")
    pl.add_argument("--max-evaluations", type=int, default=None, metavar="N",
                    help="cap on energy evaluations (default: the problem's)")
    pl.add_argument("--stages", metavar="N[,N...]", default=None,
                    help="MDP stages, e.g. 3,5 for a three-stage run, then five stages "
                         "inserted (default: the initial knots, or 5)")
    pl.add_argument("--points", metavar="Q[,Q...]", default=None,
                    help="MDP angle points per joint and stage, one per stage count "
                         "(default 3; the V15 reference: 5,3)")
    pl.add_argument("--spacing", type=float, default=None, metavar="RAD",
                    help="MDP angle spacing (default 0.2 rad)")
    pl.add_argument("--terminal-points", type=int, default=None, metavar="M",
                    help="time-scale points of the terminal stage (default 9)")
    pl.add_argument("--terminal-spacing", type=float, default=None, metavar="S",
                    help="their spacing (default: a tenth of the initial time)")
    pl.add_argument("--phase-points", type=int, default=None, metavar="Q",
                    help="phase-space points per stage (default 3)")
    pl.add_argument("--phase-spacing", type=float, default=None, metavar="DELTA",
                    help="phase-space spacing delta (default 0.1)")
    pl.add_argument("--tessellation", choices=("1d", "2d"), default="1d",
                    help="phase-space stage tessellation (default 1d, perpendicular)")
    pl.add_argument("--axis-device", choices=("curved", "flat"), default="curved",
                    help="how phase-space curves meet the thetadot = 0 axis: curved "
                         "(finite acceleration, default) or flat (planner.md's device)")
    pl.add_argument("--phase-timing", choices=("stretch", "own"), default="stretch",
                    help="free-time phase-space trajectories: every joint scaled to the "
                         "slowest one's time (stretch, default) or each on its own time, "
                         "resting at its end once it arrives (own)")
    pl.add_argument("--seed", type=int, default=0, help="seed of the stochastic baselines")
    pl.add_argument("--warm-start", metavar="SETPOINTS", default=None,
                    help="collocation: start from this setpoint file (any method's result)")
    _add_executor_options(pl)
    pl.add_argument("--plot", metavar="DIR", default=None, help="write PNG figures here")
    pl.add_argument("--quiet", action="store_true", help="no progress line on stderr")
    pl.add_argument("--json", action="store_true", help="print one JSON object")
    _add_robot_option(pl)
    pl.set_defaults(func=_plan)

    st = sub.add_parser("study", help="planner studies (random starts)",
                        description="Planner studies of planner.md.")
    st_sub = st.add_subparsers(dest="study", metavar="STUDY")
    st_sub.required = True
    rs = st_sub.add_parser(
        "random-starts", help="Powell and MDP from random starts",
        description="planner.md's random-start study: final-energy statistics per method.")
    rs.add_argument("problem", metavar="PROBLEM", help="built-in problem name or TOML file")
    rs.add_argument("--n", type=int, default=100, help="number of starts (default 100)")
    rs.add_argument("--methods", default="powell,mdp-time,mdp+powell",
                    help="comma-separated, from powell, mdp-time, mdp+powell")
    rs.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    rs.add_argument("--max-evaluations", type=int, default=None, metavar="N",
                    help="cap per method and start")
    _add_executor_options(rs)
    rs.add_argument("--plot", metavar="DIR", default=None, help="write the histograms here")
    rs.add_argument("--json", action="store_true", help="print one JSON object")
    rs.set_defaults(func=_study)
