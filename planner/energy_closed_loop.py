"""Energy by closed-loop simulation: the trajectory becomes the 100 Hz
setpoint stream of the PI controller (controller/pi_law.py, the code the
controller process runs), which drives the plant FMU (plant_fmu/plant.py, the
same FMU the emulator runs); the energy is the FMU's ``energy_total`` (the
integral of the positive part of each drive's supply power). The register
layer (I/O cards, CAN) is bypassed.

Timing convention: :mod:`station.direct_loop` (the one place it is written,
shared with the in-process runner). Cycle k at t_k = k * period reads the
encoders (plant state at t_k, quantised by the counters: floor of motor angle
times counts per radian, through the controller's joint-angle conversion,
homed at the start posture), applies setpoint row k (the trajectory at t_k),
writes the D/A at t_k with no computation delay, and holds it while the plant
integrates [t_k, t_k+1). The servos are on from t_0; the PI integral starts
at zero; the first ``ENABLE_SETTLE_CYCLES`` cycles hold the first line, as
the station's controller holds its posture while the relays pull in
(:meth:`ClosedLoopModel.window_rows`).

The energy window (planner/move_end.py): the run covers [0, T] (setpoint rows
t_0 .. t_N-1, N = T / period) plus the settling allowance ``settle_s`` (the
robot's ``move_end.settle_s`` unless given) holding the final setpoint, the
same window for every trajectory of a problem; the energy is counted over
all of it. A trajectory whose arm has not ended its move within the window
(every joint within the robot's tolerances of its goal, for the dwell, as
the encoders measure it) is inadmissible, with the joint, how far and how
fast in its reason: lagging the loop earns nothing.

>>> model = ClosedLoopModel("v15")                      # doctest: +SKIP
>>> model.evaluate(trajectory).energy_J                 # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np

from controller.calibration import calibration
from controller.master import ENABLE_SETTLE_CYCLES
from controller.pi_law import PiGains, PiLaw
from planner.energy import EnergyResult
from planner.move_end import judge, rule_of, settle_cycles, window_cycles
from plant_fmu.plant import Plant
from robot_model.parameters import ParameterError, Robot, load_robot
from station.direct_loop import direct_closed_loop

__all__ = ["ClosedLoopModel"]


class ClosedLoopModel:
    """PI controller + plant FMU, stepped together at the controller period.

    :param robot: robot name or Robot (needs ``io`` and ``amplifier`` tables).
    :param gains: PI gains and period (default PiGains(): 10 ms).
    :param settle_s: the settling allowance: time holding the final setpoint
        after the motion, counted (None: the robot's ``move_end.settle_s``).
    :param plant_overrides: FMU parameter overrides (e.g. {"step_size": 2e-3}).
    :param quantise: measure through the encoder model (default True).
    """

    name = "closed-loop"
    quantity = "current"

    def __init__(self, robot: str | Robot = "v15", gains: PiGains | None = None,
                 settle_s: float | None = None, plant_overrides: dict | None = None,
                 quantise: bool = True) -> None:
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        if not isinstance(self.robot, Robot) or self.robot.amplifier is None:
            raise ParameterError(
                f"robot {self.robot.name!r} has no servo amplifier: no closed-loop model")
        try:
            calibration(self.robot)
        except ParameterError as exc:
            raise ParameterError(f"the closed-loop model needs the I/O figures of robot "
                                 f"{self.robot.name!r}: {exc}") from None
        self.gains = (gains or PiGains()).validated()
        self.period = self.gains.period
        self.period_ms = int(round(self.period * 1000))
        if abs(self.period_ms - self.period * 1000) > 1e-9:
            raise ParameterError(f"controller period {self.period} s is not whole milliseconds")
        self.law = PiLaw.for_robot(self.robot, self.gains)
        self.move_end = rule_of(self.robot)
        self.settle_s = float(self.move_end.settle_s if settle_s is None else settle_s)
        self.settle_cycles = settle_cycles(self.settle_s, self.period, "[energy].settle_s")
        self.plant_overrides = dict(plant_overrides or {})
        self.quantise = quantise
        self.limit = float(self.robot.drives.i_max)
        self._plant = None

    @property
    def plant(self):
        """The one Plant instance, reset (not reloaded) for every run."""
        if self._plant is None:
            self._plant = Plant(self.robot, overrides=self.plant_overrides)
        return self._plant

    def close(self) -> None:
        if self._plant is not None:
            self._plant.close()
            self._plant = None

    def cycle_setpoints(self, trajectory) -> np.ndarray:
        """Setpoint rows, one per cycle: the trajectory at t_0 .. t_N-1, then
        the final setpoint for ``settle_s``."""
        return self.window_rows(trajectory.setpoints(self.period).q)

    def window_rows(self, sp: np.ndarray) -> np.ndarray:
        """The setpoint rows of the energy window for the lines ``sp`` (a
        trajectory's or a file's): lines 0 .. N-2, then the last line for
        the settling allowance. The first ``ENABLE_SETTLE_CYCLES`` rows are
        the first line: the station's controller holds the posture it stands
        in while its relays pull in (controller.master), whatever the lines
        of those cycles say, and the model starts as the station does."""
        sp = np.asarray(sp, float)
        n = window_cycles(len(sp), self.settle_s, self.period, "[energy].settle_s")
        rows = np.vstack([sp[:-1]] + [sp[-1:]] * self.settle_cycles)[:n]
        rows[1:ENABLE_SETTLE_CYCLES] = rows[0]
        return rows

    def run_setpoints(self, rows: np.ndarray, compiled: bool | None = None):
        """The loop over setpoint rows from rest at rows[0]:
        station.direct_loop.DirectResult (``compiled``: as direct_closed_loop's)."""
        rows = np.asarray(rows, float)
        plant = self.plant
        plant.reset(q_start=rows[0], overrides=self.plant_overrides)
        self.law.reset()
        return direct_closed_loop(rows, plant, self.law, self.period_ms, self.quantise,
                                  compiled=compiled)

    def evaluate(self, trajectory) -> EnergyResult:
        sp = trajectory.setpoints(self.period).q
        rows = self.window_rows(sp)
        run = self.run_setpoints(rows)
        o = self.plant.outputs()
        current = np.vstack([run.current, o.current])
        q = np.vstack([run.q_true, o.q])
        setpoint = np.vstack([rows, sp[-1:]])
        sampled = np.abs(current).max(axis=0)
        # the FMU's own peak: every integration step, not only the cycles' samples
        per_joint = np.maximum(sampled, o.current_peak)
        peak = float(per_joint.max())
        over = bool(run.overcurrent or o.overcurrent)
        end = judge(self.move_end, run.q_measured, sp[-1], self.period)
        figures = {
            "energy_dissipated_J": o.energy_dissipated,
            "energy_net_J": o.energy_net,
            "quiescent_J": o.energy_quiescent,
            "energy_per_joint_J": o.energy.tolist(),
            "max_tracking_error_rad": float(np.abs(setpoint - q).max()),
            "final_error_rad": float(np.abs(end.final_error_rad).max()),
            "move_end": end.as_dict(),
            "clipped_cycles": int(np.count_nonzero(
                np.any(np.abs(run.servo_counts) >= self.gains.limit, axis=1))),
            "peak_current_A": peak,
            "peak_current_sampled_A": float(sampled.max()),
            "window_s": end.window_s,
            "settle_s": self.settle_s,
        }
        if over or peak >= self.limit:
            j = int(np.argmax(per_joint))
            k = int(np.argmax(np.abs(current[:, j])))
            where = (f"at t = {k * self.period:.4g} s" if sampled[j] >= per_joint[j] else
                     f"between the cycles' samples (at them {sampled[j]:.4g} A, highest at "
                     f"t = {k * self.period:.4g} s)")
            reason = (f"armature current reached the {self.limit:g} A limit: joint {j + 1} "
                      f"peaks at {per_joint[j]:.4g} A {where}")
        elif not end.ended:
            reason = f"the move did not end: {end.reason}"
            figures["end_excess"] = end.excess
        else:
            reason = None
        energy = float(run.energy_total[-1] - run.energy_total[0])
        return EnergyResult(energy, reason is None, float(trajectory.duration), "current", peak,
                            self.limit, figures, reason)
