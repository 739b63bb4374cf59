"""``v15 identify``: run the excitation trajectories on the emulated robot (or
take recordings that exist), fit, write the robot file.

The excitations are setpoint files executed like any other
(:func:`planner.validation.execute.execute`, the single-process lockstep
runner, asked to read the RTI-600 just before each cycle writes the D/A, at the
end of a held period, which the fit's model of a period needs; CPU_0's
server in the four processes samples half a period after the write), each
recorded; the fit reads the recordings' controller-side channels only
(:mod:`planner.identify.measured`). With ``from_recordings`` nothing runs
and no truth is needed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from planner.identify.excitation import (ADC_NOISE_V, HELD_OUT, select_excitations,
                                         write_excitation)
from planner.identify.fit import fit_measured
from planner.identify.holdout import held_out_check
from planner.identify.measured import distinct, read_measured
from planner.identify.robot_file import write_robot_file, written_parameters
from planner.validation.execute import execute
from planner.validation.measurement import Scaling
from planner.validation.truth import load_truth
from v15base.errors import UserError
from v15base.out_folder import default_out

__all__ = ["ADC_NOISE_V", "Identification", "identify", "noise_faults"]


@dataclass
class Identification:
    fit: object                        # planner.identify.fit.FitResult
    robot_file: str
    excitations: list[str]
    recordings: list[str]
    wall_s: float
    truth: str | None = None
    runs_wall_s: float = 0.0
    plots: list[str] = field(default_factory=list)
    held_out: object = None            # planner.identify.holdout.HeldOut
    held_out_recording: str = ""

    @property
    def fit_ok(self) -> bool:
        return bool(self.held_out.fit_ok)

    def as_dict(self) -> dict:
        fit = self.fit
        return {"parameters": written_parameters(fit), "stderr": fit.stderr,
                "base_parameters": fit.base_parameters(),
                "condition_number": round(float(fit.condition_number), 3),
                "not_identifiable": fit.structure.unidentifiable(),
                "residual_rms_A": [float(x) for x in fit.residual_rms_A],
                "excitations": list(self.excitations), "runs": len(self.recordings),
                **self.held_out.as_dict(),
                "wall_s": round(self.wall_s, 2), "robot_file": self.robot_file}


def noise_faults(sigma_V: float, robot: str = "v15") -> list[dict]:
    """The adc_noise faults (docs/faults.md) on the six motor channels."""
    if sigma_V < 0:
        raise UserError(f"A/D noise {sigma_V} V: must be >= 0")
    if sigma_V == 0:
        return []
    return [{"kind": "adc_noise", "channel": int(c), "sigma_V": float(sigma_V)}
            for c in Scaling.for_robot(robot).channels]


def _split(names: list[str], held_out) -> tuple[list[int], int]:
    """Indices of the runs fitted and of the one held out (its name one of
    ``held_out``, default the held-out excitations); UserError unless there
    is exactly one."""
    wanted = tuple(held_out) if held_out else tuple(HELD_OUT)
    out = [k for k, n in enumerate(names) if n in wanted]
    if len(out) != 1:
        got = "none" if not out else ", ".join(names[k] for k in out)
        raise UserError(f"held-out run: {got} of the runs is named {' or '.join(wanted)}; "
                        "every fit is validated on exactly one run it is not fitted to "
                        "(name it with --held-out)")
    return [k for k in range(len(names)) if k != out[0]], out[0]


def identify(truth="nominal", from_recordings=None, out=None, folder=None, excitations=None,
             engine: str = "inprocess", adc_noise_V: float = ADC_NOISE_V, seed: int = 0,
             progress: Callable[[str], None] | None = None, held_out=None) -> Identification:
    """Identify (see the module text). ``folder`` holds the excitation files
    and recordings (default ``out/identify-<time>/``); ``out`` the robot file
    (default ``FOLDER/robot.toml``). One run (``held_out``, by name: default
    the held-out excitation ``three-joints``) is not fitted: the identified
    model predicts it, which says whether the fit holds
    (:mod:`planner.identify.holdout`)."""
    if engine != "inprocess":
        raise UserError(f"engine {engine!r}: the fit needs the RTI-600 sampled at the end of a "
                        "held D/A period, as the single-process runner (inprocess) samples it")
    t0 = time.perf_counter()
    say = progress or (lambda text: None)
    truth_name = None
    if from_recordings:
        paths = [Path(p) for p in from_recordings]
        runs = [read_measured(p) for p in paths]      # each checked before fitting
        distinct(runs)
        names = [p.stem for p in paths]
        _split(names, held_out)
        folder = Path(folder) if folder is not None else None
        runs_wall = 0.0
    else:
        truth_obj = load_truth(truth) if isinstance(truth, str) else truth
        truth_name = truth_obj.name
        chosen = select_excitations(excitations)
        _split([ex.name for ex in chosen], held_out)
        faults = noise_faults(adc_noise_V)
        folder = Path(folder) if folder is not None else default_out("identify")
        recs = folder / "recordings"
        kept = sorted(p.name for p in recs.glob("*.mcap")) if recs.exists() else []
        if kept:
            raise UserError(f"{folder}: holds recordings of an earlier identification "
                            f"({', '.join(kept)}); choose another folder, or fit them with "
                            "--from (nothing recorded is overwritten)")
        runs, paths, names = [], [], []
        for k, ex in enumerate(chosen):
            sp = write_excitation(ex, folder / "excitations" / f"{ex.name}.sp")
            rec = recs / f"{ex.name}.mcap"
            say(f"excitation {ex.name} [{k + 1}/{len(chosen)}] on truth {truth_name} ({engine})")
            result = execute(sp, truth_obj, engine=engine, record=rec, seed=seed + k,
                             faults=faults, sample_offset_ms=0)
            if result.summary.get("faults"):
                raise UserError(f"excitation {ex.name}: the run faulted "
                                f"({result.summary['faults'][0]}); recording kept: {rec}")
            paths.append(rec)
            names.append(ex.name)
            runs.append(read_measured(rec, ex.name))
        runs_wall = time.perf_counter() - t0
    fitted, kept_out = _split(names, held_out)
    all_runs = runs
    runs = [all_runs[k] for k in fitted]
    say(f"fitting {sum(len(r) for r in runs)} samples of {len(runs)} runs; "
        f"{names[kept_out]} held out")
    fit = fit_measured(runs)
    verdict = held_out_check(fit, all_runs[kept_out], adc_noise_V, all_runs, seed=seed)
    say(verdict.verdict())
    if out is None:
        if folder is None:
            raise UserError("--from without --out: name the robot file to write (--out ROBOT.toml)")
        out = folder / "robot.toml"
    how = f"truth {truth_name}" if truth_name else "recordings"
    fitted_names = [names[k] for k in fitted]
    robot_file = write_robot_file(fit, out, description=(
        f"identified from {len(runs)} runs ({', '.join(fitted_names)}; {how})"),
        verdict=verdict.verdict())
    return Identification(fit, str(robot_file), fitted_names, [str(paths[k]) for k in fitted],
                          time.perf_counter() - t0, truth_name, runs_wall, held_out=verdict,
                          held_out_recording=str(paths[kept_out]))
