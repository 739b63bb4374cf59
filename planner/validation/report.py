"""``v15 report``: the comparison table of the original experiment for the
V15 pick-and-place - rows initial, three-stage time domain, five-stage time
domain, phase space; columns model energy, % reduction, evaluations,
measured energy on the emulated robot, % reduction.

The pipeline: plan the rows (:mod:`planner.validation.plan_rows`), execute
each setpoint file on the emulated robot and measure it
(:mod:`planner.validation.validate`), tabulate, plot. One output folder::

    OUT/setpoints/<row>.sp      the planned trajectories (headers: model energy, method, evaluations)
    OUT/recordings/<row>.mcap   the executions (v15 export reads them)
    OUT/plots/*.png             energy per row, joint angles, currents, energy over time
    OUT/report.md, report.json  the table

Reductions are relative to the initial row: model against the model's
initial energy, measured against the measured initial energy.
``--json`` prints ``{"rows": [{"trajectory", "model_energy_J",
"model_reduction_pct", "evaluations", "measured_energy_J",
"measured_reduction_pct"}, ...]}`` in the table's order (each row also
carries its method, files, the model-to-measured difference and the
admissibility).
"""

from __future__ import annotations

import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from controller.setpoint_file import read_setpoints
from planner.identify.identify import identify
from planner.robot_choice import resolve_robot
from planner.validation.plan_rows import PlannedRow, plan_rows
from planner.validation.plots import report_plots
from planner.validation.prediction import predicted_energy
from planner.validation.truth import load_truth
from planner.validation.validate import ValidationResult, validate
from v15base.errors import UserError
from v15base.json_text import json_text
from v15base.out_folder import default_out

__all__ = ["Report", "build_report", "progress_printer", "run_report_command"]


def _reduction(initial: float | None, value: float | None) -> float | None:
    if initial is None or value is None or not initial:
        return None
    return 100.0 * (initial - value) / initial


@dataclass
class Report:
    planned: list[PlannedRow]
    validations: list            # ValidationResult per row (None if not executed)
    truth: str
    engine: str
    profile: str
    out_dir: str
    wall_s: float = 0.0
    plots: list[str] = field(default_factory=list)
    robot: str | None = None               # the planning model's robot when not the problem's
    identification: object = None          # planner.identify.identify.Identification
    identified_energy_J: list = field(default_factory=list)   # per row, the identified model's
    truth_initial_J: float | None = None   # the initial row on the truth's own model (regret rows)

    def model_energies(self) -> list:
        """Per row, the model energy over the executed window: the
        validation's (the file's estimate, or its prediction over the window
        when the file counted another), else the planned one."""
        return [v.model_energy_J if v is not None and v.model_energy_J is not None
                else p.model_energy_J for p, v in zip(self.planned, self.validations)]

    def rows(self) -> list[dict]:
        models = self.model_energies()
        m0 = models[0] if models else None
        v0 = self.validations[0].measured_energy_J if self.validations and self.validations[0] \
            else None
        out = []
        for k, (p, v, model) in enumerate(zip(self.planned, self.validations, models)):
            measured = v.measured_energy_J if v is not None else None
            d = v.as_dict() if v is not None else {}
            # a row planned on the identified model: its reduction against that model's initial
            own0 = (self.identified_energy_J[0] if p.key.endswith("-identified")
                    and self.identified_energy_J else
                    self.truth_initial_J if p.key.endswith("-truth") else m0)
            out.append({
                "trajectory": p.label,
                "key": p.key,
                "model_energy_J": model,
                "model_reduction_pct": _reduction(own0, model),
                "evaluations": p.evaluations,
                "measured_energy_J": measured,
                "measured_reduction_pct": _reduction(v0, measured),
                "difference_pct": d.get("difference_pct"),
                "method": p.method,
                "admissible": d.get("admissible", p.admissible),
                "reason": d.get("reason"),
                "final_error_rad": d.get("final_error_rad"),
                "settling_time_s": d.get("settling_time_s"),
                "move_ended": (d.get("move_end") or {}).get("ended"),
                "sampling_J": d.get("sampling_J"),
                "quantisation_J": d.get("quantisation_J"),
                "peak_current_A": d.get("peak_current_A"),
                "tracking_max_rad": d.get("tracking_max_rad"),
                "implausible_channels": d.get("implausible_channels"),
                "faults": d.get("faults", []),
                "quantisation_bound_J": d.get("quantisation_bound_J"),
                "plant_energy_J": d.get("plant_energy_J"),
                "setpoints": p.setpoints,
                "recording": d.get("recording"),
                "planning_s": round(p.wall_s, 1),
                "stopped": p.note,
            })
        if self.identification is not None:
            ok = self.identification.fit_ok
            for row, e in zip(out, self.identified_energy_J):
                m = row["measured_energy_J"]
                # the identified column of every row, and the row planned on it, stand
                # on the fit: say on each whether it holds
                row["identified_fit_ok"] = ok
                row["identified_model_energy_J"] = e
                row["identified_difference_pct"] = (None if e is None or m is None or not e
                                                    else 100.0 * (m - e) / e)
        return out

    def as_dict(self) -> dict:
        d = {"rows": self.rows(), "truth": self.truth, "engine": self.engine,
             "profile": self.profile, "out": self.out_dir, "plots": self.plots,
             "wall_s": round(self.wall_s, 1)}
        if self.robot is not None:
            d["robot"] = self.robot
        if self.identification is not None:
            d["identification"] = self.identification.as_dict()
            d["regret_pct"] = self.regret_pct()
        return d

    def regret_pct(self) -> float | None:
        """How much more the phase-space trajectory planned on the identified
        model costs than the one planned on the truth itself, both measured
        on the truth (percent of the latter); None without both rows."""
        by_key = {p.key: v for p, v in zip(self.planned, self.validations)}
        mine, best = by_key.get("phase-identified"), by_key.get("phase-truth")
        if mine is None or best is None or not best.measured_energy_J:
            return None
        return 100.0 * (mine.measured_energy_J - best.measured_energy_J) / best.measured_energy_J

    def markdown(self) -> str:
        def f(x, fmt="{:.1f}"):
            return "-" if x is None else fmt.format(x)

        ident = self.identification is not None
        lines = ["| trajectory | model energy (J) | reduction (%) | evaluations | "
                 "measured energy (J) | reduction (%) | measured vs model (%) |"
                 + (" identified model (J) | measured vs identified (%) |" if ident else ""),
                 "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
                 + (" ---: | ---: |" if ident else "")]
        bad_fit = ident and not self.identification.fit_ok
        for r in self.rows():
            on_fit = " (!)" if bad_fit and r["key"].endswith("-identified") else ""
            lines.append(f"| {r['trajectory']}{on_fit} | {f(r['model_energy_J'])} | "
                         f"{f(r['model_reduction_pct'])} | {r['evaluations']} | "
                         f"{f(r['measured_energy_J'])} | {f(r['measured_reduction_pct'])} | "
                         f"{f(r['difference_pct'], '{:+.1f}')} |"
                         + (f" {f(r['identified_model_energy_J'])}{' (!)' if bad_fit else ''} | "
                            f"{f(r['identified_difference_pct'], '{:+.1f}')} |" if ident else ""))
        lines += ["", "| trajectory | final error (mrad) | settled at (s) | sampling (J) | "
                      "quantisation (J, bound) | verdict |",
                  "| --- | --- | ---: | ---: | ---: | --- |"]
        for r in self.rows():
            fe = r["final_error_rad"]
            verdict = "admissible" if r["admissible"] else f"**inadmissible**: {r['reason']}"
            q, qb = r["quantisation_J"], r["quantisation_bound_J"]
            lines.append(f"| {r['trajectory']} | "
                         + ("-" if fe is None else ", ".join(f"{1000.0 * x:+.2f}" for x in fe))
                         + f" | {f(r['settling_time_s'], '{:.2f}')} | "
                         f"{f(r['sampling_J'], '{:+.1f}')} | "
                         f"{f(q, '{:+.2f}')} ({f(qb, '{:.1f}')}) | {verdict} |")
        for r in self.rows():
            if r["faults"]:
                lines.append(f"| (!) {r['trajectory']}: the run faulted ({r['faults'][0]}); "
                             "its measurement is not the trajectory's | | | | | |")
            if r["implausible_channels"]:
                lines.append(f"| (!) {r['trajectory']}: implausible A/D channels "
                             f"{r['implausible_channels']} | | | | | |")
        methods = ", ".join(f"{r['trajectory']}: {r['method']}" for r in self.rows())
        how = self.profile if self.profile.startswith("reused") else f"profile {self.profile}"
        lines += ["", f"V15 pick and place, 20 s. Planned with: {methods} ({how}"
                      + (f", model on robot {self.robot}" if self.robot else "") + "). "
                      f"Measured on the emulated robot ({self.engine}, truth "
                      f"{self.truth}) from the RTI-600's current-monitor and tachometer "
                      "channels; reductions against the initial row."]
        if ident:
            i = self.identification
            lines += ["", f"Identified on truth {i.truth} from {len(i.recordings)} excitation "
                          f"runs ({', '.join(i.excitations)}; {i.wall_s:.1f} s): robot file "
                          f"{i.robot_file}. The identified-model column is each trajectory "
                          "predicted on it; the row \"phase space, identified model\" was "
                          "planned on it, \"phase space, truth model\" on the truth itself. "
                          + i.held_out.verdict() + "."]
            regret = self.regret_pct()
            if regret is not None:
                lines += ["", f"Regret of the identified plan: {regret:+.2f} % (the phase-space "
                              "row planned on the identified model against the one planned on "
                              "the truth itself, both measured on the truth; docs/validation.md, "
                              "\"Regret\")."]
            if bad_fit:
                lines += ["", "(!) The fit does not hold: the identified-model column and the "
                              "rows planned on the identified model are built on a model that "
                              "does not explain the robot's currents (docs/identification.md, "
                              "\"Does the fit hold?\")."]
        return "\n".join(lines)


def _fresh(path: Path) -> Path:
    """path, or path with -2, -3, ... when it exists (a recording is never overwritten)."""
    out, n = path, 1
    while out.exists():
        n += 1
        out = path.with_name(f"{path.stem}-{n}{path.suffix}")
    return out


def build_report(out_dir, profile: str = "quick", truth: str = "nominal",
                 engine: str = "processes", workers: int = 2, reuse: bool = False,
                 plots: bool = True, progress: Callable[[str], None] | None = None,
                 robot=None, identify: bool = False, identify_options: dict | None = None,
                 executions: int = 2) -> Report:
    """Plan, execute, measure, tabulate and plot into ``out_dir``. ``robot``:
    plan on this robot's model (a name or a robot file). ``identify``: then
    identify the robot on the same truth (``OUT/identify/``), predict every
    row on the identified model, plan the phase-space row (and the
    three-stage row it starts from) on it and execute it: the row "phase
    space, identified model". ``executions``: rows executed at a time on the
    processes engine, each in a worker process."""

    t0 = time.perf_counter()
    out = Path(out_dir)
    say = progress or (lambda text: None)
    truth_obj = load_truth(truth)          # checked before any planning
    if robot is not None:
        resolve_robot(robot)
    kept = sorted(p.name for p in (out / "recordings").glob("*.mcap")) if out.exists() else []
    if kept and not reuse:
        raise UserError(f"{out}: holds the recordings of an earlier report ({', '.join(kept)}); "
                        "choose another --out, or --reuse to execute its setpoint files again "
                        "(new recordings beside the old: nothing recorded is overwritten)")
    planned = plan_rows(out / "setpoints", profile, workers, say, reuse, robot=robot)
    validations = []

    def execute_row(k: int, row, total: int, running=None, note: str = "") -> None:
        """Execute ``row`` (or take the result of ``running``, a future)."""
        say(f"executing {row.label} on the emulated robot ({engine}, truth {truth_obj.name}) "
            f"[{k + 1}/{total}]{note}")
        if running is not None:
            v = running.result()
        else:
            v = validate(row.setpoints, truth_obj, engine=engine,
                         record=_fresh(out / "recordings" / f"{row.key}.mcap"),
                         progress=lambda text: say("  " + text))
        say(f"  measured {v.measured_energy_J:.1f} J (model {row.model_energy_J:.1f} J)")
        validations.append(v)

    total = len(planned) + (1 if identify else 0)
    if engine == "processes" and executions > 1 and len(planned) > 1:
        # each row a lockstep run of its own (its ports, its recording): what
        # it measures does not depend on how many run at once
        records = [_fresh(out / "recordings" / f"{row.key}.mcap") for row in planned]
        with ProcessPoolExecutor(min(executions, len(planned)),
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(_execute, row.setpoints, truth_obj, engine, record)
                       for row, record in zip(planned, records)]
            for k, (row, future) in enumerate(zip(planned, futures)):
                execute_row(k, row, total, future, f", {executions} at a time")
    else:
        for k, row in enumerate(planned):
            execute_row(k, row, total)
    report = Report(planned, validations, truth_obj.name, engine,
                    "reused setpoint files" if reuse and all(p.note == "reused" for p in planned)
                    else profile, str(out), robot=None if robot is None else str(robot))
    if identify:
        _identify_and_replan(report, out, profile, truth_obj, workers, reuse, say, execute_row,
                             identify_options or {})
    if plots:
        say("plotting")
        report.plots = [str(p) for p in report_plots(report, out / "plots")]
    report.wall_s = time.perf_counter() - t0
    # a report run again over the same files goes beside the earlier one
    _fresh(out / "report.md").write_text(report.markdown() + "\n")
    _fresh(out / "report.json").write_text(json_text(report.as_dict(), indent=1))
    return report


def _execute(setpoints, truth_obj, engine: str, record) -> ValidationResult:
    """One row's execution in a worker process (no progress lines)."""
    return validate(setpoints, truth_obj, engine=engine, record=record)


def _identify_and_replan(report: Report, out: Path, profile: str, truth_obj, workers: int,
                         reuse: bool, say, execute_row, options: dict) -> None:
    """Identify on the report's truth, predict its rows on the identified
    model, plan and execute the phase-space row on it."""
    folder = out / "identify"
    n = 1
    while (folder / "recordings").exists():
        n += 1
        folder = out / f"identify-{n}"
    say(f"identifying the robot on truth {truth_obj.name} -> {folder}/")
    ident = identify(truth_obj, folder=folder, progress=lambda text: say("  " + text), **options)
    fit = ident.fit
    say(f"  link 3 {fit.mass_3:.2f} kg, friction tau_mu "
        + ", ".join(f"{x:.3g}" for x in fit.tau_mu) + f" N m ({ident.wall_s:.1f} s)")
    report.identification = ident
    report.identified_energy_J = [predicted_energy(read_setpoints(p.setpoints), ident.robot_file)
                                  for p in report.planned]
    # planned again for every identification (a later one's files in setpoints/identify-N/)
    where = out / "setpoints" if n == 1 else out / "setpoints" / folder.name
    rows = plan_rows(where, profile, workers, say, False, rows=("initial", "time3", "phase"),
                     robot=ident.robot_file, tag="identified")
    phase = rows[-1]
    execute_row(len(report.planned), phase, len(report.planned) + 2)
    report.planned.append(phase)
    if report.profile.startswith("reused"):
        report.profile = f"reused setpoint files; the identified rows: profile {profile}"
    report.identified_energy_J.append(phase.model_energy_J)
    # the regret: the same rows planned on the truth itself (known in
    # emulation), executed; how much more the identified plan costs, measured
    truth_rows = plan_rows(where, profile, workers, say, False, rows=("initial", "time3", "phase"),
                           robot=truth_robot(truth_obj), tag="truth")
    best = truth_rows[-1]
    report.truth_initial_J = truth_rows[0].model_energy_J
    execute_row(len(report.planned), best, len(report.planned) + 1)
    report.planned.append(best)
    report.identified_energy_J.append(predicted_energy(read_setpoints(best.setpoints),
                                                       ident.robot_file))


def truth_robot(truth_obj) -> str:
    """The robot a truth plans as: a robots.toml name or the truth file."""
    from planner.validation.truth import TRUTHS

    return TRUTHS.get(truth_obj.name) or truth_obj.source


def progress_printer(quiet: bool) -> Callable[[str], None] | None:
    if quiet:
        return None
    t0 = time.perf_counter()

    def say(text: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {text}", file=sys.stderr, flush=True)

    return say


def run_report_command(args) -> int:
    out = Path(args.out) if args.out else default_out("report")
    report = build_report(out, args.profile, args.truth, args.engine, args.workers, args.reuse,
                          not args.no_plots, progress_printer(args.quiet or args.json),
                          robot=args.robot, identify=args.identify)
    if args.json:
        print(json_text(report.as_dict()))
    else:
        print(report.markdown())
        print(f"\nsetpoints, recordings, plots and the table: {out}/")
    return 0
