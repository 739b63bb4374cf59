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

from planner.identify.excitation import select_excitations, write_excitation
from planner.identify.fit import fit_measured
from planner.identify.measured import distinct, read_measured
from planner.identify.robot_file import write_robot_file, written_parameters
from planner.validation.execute import execute
from planner.validation.measurement import Scaling
from planner.validation.truth import load_truth
from v15base.errors import UserError
from v15base.out_folder import default_out

__all__ = ["ADC_NOISE_V", "Identification", "identify", "noise_faults"]

ADC_NOISE_V = 0.003        # V, Gaussian noise of every RTI-600 conversion during excitation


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

    def as_dict(self) -> dict:
        return {"parameters": written_parameters(self.fit), "stderr": self.fit.stderr,
                "residual_rms_A": [float(x) for x in self.fit.residual_rms_A],
                "excitations": list(self.excitations), "runs": len(self.recordings),
                "wall_s": round(self.wall_s, 2), "robot_file": self.robot_file}


def noise_faults(sigma_V: float, robot: str = "v15") -> list[dict]:
    """The adc_noise faults (docs/faults.md) on the six motor channels."""
    if sigma_V < 0:
        raise UserError(f"A/D noise {sigma_V} V: must be >= 0")
    if sigma_V == 0:
        return []
    return [{"kind": "adc_noise", "channel": int(c), "sigma_V": float(sigma_V)}
            for c in Scaling.for_robot(robot).channels]


def identify(truth="nominal", from_recordings=None, out=None, folder=None, excitations=None,
             engine: str = "inprocess", adc_noise_V: float = ADC_NOISE_V, seed: int = 0,
             progress: Callable[[str], None] | None = None) -> Identification:
    """Identify (see the module text). ``folder`` holds the excitation files
    and recordings (default ``out/identify-<time>/``); ``out`` the robot file
    (default ``FOLDER/robot.toml``)."""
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
        folder = Path(folder) if folder is not None else None
        runs_wall = 0.0
    else:
        truth_obj = load_truth(truth) if isinstance(truth, str) else truth
        truth_name = truth_obj.name
        chosen = select_excitations(excitations)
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
    say(f"fitting {sum(len(r) for r in runs)} samples of {len(runs)} runs")
    fit = fit_measured(runs)
    if out is None:
        if folder is None:
            raise UserError("--from without --out: name the robot file to write (--out ROBOT.toml)")
        out = folder / "robot.toml"
    how = f"truth {truth_name}" if truth_name else "recordings"
    robot_file = write_robot_file(fit, out, description=(
        f"identified from {len(runs)} runs ({', '.join(names)}; {how})"))
    return Identification(fit, str(robot_file), names, [str(p) for p in paths],
                          time.perf_counter() - t0, truth_name, runs_wall)
