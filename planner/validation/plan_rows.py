"""The trajectories of the V15 pick-and-place report, planned in the
original experiment's order and written as setpoint files:

1. **initial**: the problem's initial C2 cubic through three stages (one
   evaluation);
2. **three-stage time domain**: MDP in the time domain on the three stages
   (5 points per joint and intermediate stage, 125 points, spaced 0.2 rad);
3. **five-stage time domain**: two stages inserted so that their zeroth
   points leave the three-stage optimum unchanged, MDP again (3 points per
   joint, 27 per stage, 0.2 rad);
4. **phase space**: MDP in phase space (3 points per intermediate stage,
   delta = 0.1), its control vertices derived from the three-stage result.

A *profile* sets the method and its budget per row: ``reference`` is the
sequence above with the problem's own budget; ``quick`` (the demo's) keeps
the order and the representations but caps the evaluations so that the
whole demo runs in a few minutes on two cores: the three-stage MDP for three
passes (it reaches its optimum in the third; further passes at the tightened
spacing only confirm it), the five-stage row by Powell's method from the
inserted stages with 120 evaluations (one five-stage MDP pass alone is 1431
closed-loop runs), the phase-space MDP to its own stopping rule (470
evaluations on the pick and place; a budget of 600). ``smoke`` runs the pipeline in seconds for the tests
(every method stops at a budget of 2). Every row's method and budget is in
its setpoint file's header and the report.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from controller.setpoint_file import read_setpoints
from planner.evaluation import Evaluator
from planner.mdp_phase import MdpPhase
from planner.mdp_time import MdpTime, insert_stages
from planner.optimizer import Powell
from planner.parallel import open_executor
from planner.problem import load_problem
from planner.setpoint_output import write_planned
from planner.validation.profiles import PROFILES, RowPlan
from v15base.errors import UserError

__all__ = ["PROFILES", "PlannedRow", "ROWS", "RowPlan", "plan_rows"]

PROBLEM = "v15-pick-place"
ROWS = (("initial", "initial"), ("time3", "three-stage time domain"),
        ("time5", "five-stage time domain"), ("phase", "phase space"))


@dataclass
class PlannedRow:
    key: str
    label: str
    setpoints: str
    model_energy_J: float
    evaluations: int
    method: str
    wall_s: float
    admissible: bool
    trajectory: object = None
    note: str = ""


def _optimizer(plan: RowPlan):
    opts = dict(plan.options)
    if plan.method == "mdp-time":
        return MdpTime(**opts)
    if plan.method == "mdp-phase":
        return MdpPhase(**opts)
    if plan.method == "powell":
        opts.pop("stages", None)
        return Powell(refine=False, **opts)
    raise ValueError(f"unknown planning method {plan.method!r}")


def _start(plan: RowPlan, done: dict):
    """The trajectory a row starts from (stages inserted for Powell)."""
    if plan.start is None:
        return None
    traj = done[plan.start].trajectory
    if plan.method == "powell" and "stages" in plan.options:
        traj = insert_stages(traj, int(plan.options["stages"]))
    return traj


def write_row(path: Path, problem, trajectory, evaluation, method: str, representation: str,
              evaluations: int, label: str) -> None:
    """The row's setpoint file, its header as ``v15 plan --out`` writes it."""
    write_planned(path, problem, trajectory, evaluation, method, representation, evaluations,
                  "v15 report (" + label + ")", {"trajectory": label})


def _reused(path: Path, key: str, label: str) -> PlannedRow | None:
    if not path.exists():
        return None
    h = read_setpoints(path, robot="v15").header
    return PlannedRow(key, label, str(path), float(h.get("energy_estimate_J", float("nan"))),
                      int(h.get("evaluations", 0)), str(h.get("method", "?")), 0.0,
                      bool(h.get("admissible", True)), None, "reused")


def plan_rows(out_dir, profile: str = "quick", workers: int = 2,
              progress: Callable[[str], None] | None = None, reuse: bool = False,
              rows=("initial", "time3", "time5", "phase"), robot=None,
              tag: str = "") -> list[PlannedRow]:
    """Plan the report's rows into ``out_dir/<key>.sp`` (see the module text).
    With ``reuse`` an existing file is taken as it is (its header holds the
    model energy and the evaluations), and planning continues from the
    first row that is missing. ``robot``: the model is built on this robot
    (a name of robots.toml or a robot file) instead of the problem's; ``tag``
    names such rows: files ``<key>-<tag>.sp``, labels ``"<label>, <tag>
    model"``, keys ``<key>-<tag>``."""
    if profile not in PROFILES:
        raise UserError(f"profile {profile!r}: expected one of {', '.join(PROFILES)}")
    plans = PROFILES[profile]
    labels = dict(ROWS)
    if tag:
        labels = {k: f"{v}, {tag} model" for k, v in labels.items()}
    suffix = f"-{tag}" if tag else ""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda text: None)
    problem = load_problem(PROBLEM).with_robot(robot)
    done: dict[str, PlannedRow] = {}
    try:
        if reuse:
            for key in rows:
                r = _reused(out / f"{key}{suffix}.sp", key + suffix, labels[key])
                if r is None:
                    break
                done[key] = r
            if len(done) == len(rows):
                return [done[k] for k in rows]
            if done:
                # later rows start from a trajectory: plan again from the start
                say("reuse: later rows need the planned trajectories; planning them again")
                done.clear()
        with open_executor("local", workers=workers, problem=problem) as ex:
            last = {"t": 0.0}

            def on_evaluation(ev) -> None:
                now = time.perf_counter()
                if now - last["t"] >= 2.0 and ev.best is not None:
                    last["t"] = now
                    say(f"  {ev.evaluations} evaluations, best {ev.best[0].result.energy_J:.1f} J")

            for key in rows:
                plan = plans[key]
                path = out / f"{key}{suffix}.sp"
                t0 = time.perf_counter()
                say(f"planning {labels[key]} ({plan.method}"
                    + (f", at most {plan.options['max_evaluations']} evaluations"
                       if "max_evaluations" in plan.options else "") + ")")
                ev = Evaluator(problem, executor=ex, on_evaluation=on_evaluation)
                if plan.method == "evaluate":
                    traj = problem.initial_time_domain()
                    best = ev.evaluate(traj)
                    evaluations, rep, note = 1, problem.representation, ""
                else:
                    result = _optimizer(plan).run(problem, evaluator=ev, initial=_start(plan, done))
                    traj, best = result.trajectory, result.best
                    evaluations, rep, note = result.evaluations, result.representation, result.stopped
                write_row(path, problem, traj, best, plan.method, rep, evaluations, labels[key])
                done[key] = PlannedRow(key + suffix, labels[key], str(path), best.result.energy_J,
                                       evaluations, plan.method, time.perf_counter() - t0,
                                       best.admissible, traj, note)
                say(f"  {labels[key]}: model energy {best.result.energy_J:.1f} J after "
                    f"{evaluations} evaluations ({time.perf_counter() - t0:.0f} s)")
    finally:
        problem.close()
    return [done[k] for k in rows]
