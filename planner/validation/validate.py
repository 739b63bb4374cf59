"""``v15 validate``: execute a setpoint file on the emulated robot, measure
its energy from the RTI-600 channels as the original experiment measured the
real robot, and compare with the model estimate in the file's header.

The result (``--json``)::

    {"model_energy_J", "measured_energy_J", "difference_pct",
     "tracking_rms_rad": [3], "tracking_max_rad": [3], "peak_current_A": [3],
     "overcurrent", ...}

``difference_pct`` = 100 (measured - model) / model (None without a model
estimate). Tracking error: the setpoint each cycle applied minus the joint
angles it measured, over the cycles that applied the file's lines. Beyond the
required keys: ``admissible``, ``faults`` (fatal errors during the run: then
the figures do not measure the trajectory, and the command exits with 1),
``plant_energy_J`` (the FMU's supply energy over the same window, truth),
``quantisation_bound_J``, per-joint energies, the channel checks, the truth,
the engine and the recording.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.robot_choice import resolve_robot
from planner.validation.execute import Execution, execute
from planner.validation.measurement import EnergyMeasurement, measure
from planner.validation.prediction import predicted_energy

__all__ = ["ValidationResult", "validate", "validation_of"]


@dataclass
class ValidationResult:
    execution: Execution
    measurement: EnergyMeasurement
    model_energy_J: float | None
    tracking_rms_rad: list[float]
    tracking_max_rad: list[float]
    plant_energy_J: float | None
    plant_overcurrent: bool
    model_robot: str | None = None      # the model energy is this robot's prediction (--robot)

    @property
    def measured_energy_J(self) -> float:
        return self.measurement.energy_J

    @property
    def difference_pct(self) -> float | None:
        m = self.model_energy_J
        if m is None or m == 0:
            return None
        return 100.0 * (self.measured_energy_J - m) / m

    @property
    def faults(self) -> list[str]:
        """Fatal errors and lost processes of the run (a run with any is no
        measurement of the trajectory)."""
        return [str(f) for f in self.execution.summary.get("faults", [])]

    @property
    def overcurrent(self) -> bool:
        return bool(self.measurement.overcurrent or self.plant_overcurrent)

    def as_dict(self) -> dict:
        ex = self.execution
        m = self.measurement
        return {
            "model_energy_J": self.model_energy_J,
            "measured_energy_J": self.measured_energy_J,
            "difference_pct": self.difference_pct,
            "tracking_rms_rad": self.tracking_rms_rad,
            "tracking_max_rad": self.tracking_max_rad,
            "peak_current_A": m.peak_current_A,
            "overcurrent": self.overcurrent,
            "admissible": not self.overcurrent,
            "faults": self.faults,
            "measured_per_joint_J": m.per_joint_J,
            "quantisation_bound_J": m.quantisation_bound_J,
            "plant_energy_J": self.plant_energy_J,
            "samples": m.samples,
            "sample_period_ms": m.sample_period_ms,
            "window_ms": [ex.t_from_ms, ex.t_to_ms],
            "implausible_channels": [c.channel for c in m.implausible],
            "channels": [c.as_dict() for c in m.channels],
            "truth": ex.truth.name,
            "truth_overrides": ex.truth.overrides,
            "engine": ex.engine,
            "mode": ex.mode,
            "setpoints": ex.path,
            "recording": ex.recording,
            "wall_s": round(ex.wall_s, 3),
            "model_robot": self.model_robot,
        }


def _model_energy(header: dict) -> float | None:
    v = header.get("energy_estimate_J")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v)


def validation_of(ex: Execution, **check_options) -> ValidationResult:
    """Measure and compare an execution."""
    d = ex.data
    m = measure(d.samples, d.cycles, t_from_ms=ex.t_from_ms, t_to_ms=ex.t_to_ms, **check_options)
    t = d.cycles.t_ms
    inside = (t >= ex.t_from_ms) & (t < ex.t_to_ms)
    err = d.setpoint[inside] - d.cycles.q[inside]
    rms = np.sqrt(np.mean(err ** 2, axis=0)) if len(err) else np.zeros(3)
    mx = np.abs(err).max(axis=0) if len(err) else np.zeros(3)
    plant_over = bool(np.any(d.plant.get("overcurrent", np.zeros(0, bool))))
    return ValidationResult(ex, m, _model_energy(ex.setpoints.header),
                            [float(x) for x in rms], [float(x) for x in mx],
                            d.plant_energy(ex.t_from_ms, ex.t_to_ms), plant_over)


def validate(path, truth="nominal", robot=None, **execute_options) -> ValidationResult:
    """Execute ``path`` (see :func:`planner.validation.execute.execute` for
    the options) and measure it. ``robot`` (a name of robots.toml or a robot
    file): the model energy is that robot's closed-loop prediction of the
    file (:mod:`planner.validation.prediction`) instead of its header's."""
    if robot is not None:
        resolve_robot(robot)                        # checked before anything moves
    result = validation_of(execute(path, truth, **execute_options))
    if robot is not None:
        result.model_energy_J = predicted_energy(result.execution.setpoints, robot)
        result.model_robot = str(robot)
    return result
