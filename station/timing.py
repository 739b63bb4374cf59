"""The timing convention of one control cycle, shared by the lockstep runner
and the planner's fast closed-loop energy model.

Cycle k runs at t_k = k * T (T the controller period, whole ms):

1. the encoders are read: the measured joint angles are those of the plant
   at t_k (quantised by the 16-bit counters: floor of motor angle times counts
   per radian, through the software encoder and the transmission matrix);
2. setpoint row k (the setpoint *for* t_k) is applied together with them;
3. the law's servo counts are written to the D/A at t_k, in the same instant
   of virtual time (the computation takes no virtual time);
4. the D/A value is held (zero-order hold) over [t_k, t_k + T): the plant
   integrates T with constant amplifier input K_DAC * counts.

So there is no delay between the encoder read and the D/A write, and the
setpoint of row k first influences the plant on [t_k, t_{k+1}). The servos are
enabled from t_0. :func:`closed_loop_cycle` is that cycle in one function;
:func:`direct_closed_loop` loops it over a setpoint array on a bare Plant, the
model the planner's energy evaluation uses, and agrees with the lockstep
runner (the controller talking to the emulated I/O cards through registers)
to the last bit when the runner starts homed at the plant's start posture.
With the PI law it runs its cycles in C (:mod:`station.direct_loop`: the
same arithmetic and FMI calls, the same bits, a fraction of the time); the
Python loop here stays the reference (``compiled=False``).

>>> cycle_time_s(3, period_ms=10)
0.03
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from controller.calibration import calibration
from controller.joint_angles import JointAngles
from v15base.errors import UserError

__all__ = ["DirectResult", "EncoderModel", "closed_loop_cycle", "cycle_time_s",
           "direct_closed_loop"]


def cycle_time_s(k: int, period_ms: int) -> float:
    """Virtual time of cycle k (s): its encoder read, setpoint and D/A write."""
    return k * period_ms / 1000.0


class EncoderModel:
    """Measured joint angles from the plant's motor angles the way the cards'
    counters and the software encoder produce them, zeroed at a known posture
    (the lockstep runner's ``homing="skip"``)."""

    def __init__(self, robot, q_known: Sequence[float], motor_angle0: Sequence[float]) -> None:
        self.counts_per_rad = calibration(robot).encoder_counts_per_rev / (2.0 * math.pi)
        self.angles = JointAngles.for_robot(robot)
        self.zero_counts = [math.floor(m * self.counts_per_rad) for m in motor_angle0]
        self.angles.set_posture(q_known, [0, 0, 0])

    def measured(self, motor_angle: Sequence[float]) -> np.ndarray:
        c = [math.floor(m * self.counts_per_rad) - c0
             for m, c0 in zip(motor_angle, self.zero_counts)]
        return self.angles.angles(c)


def closed_loop_cycle(law, plant, setpoint, measured_q, period_ms: int, K_DAC: float) -> np.ndarray:
    """One cycle of the convention: law on (setpoint, measured at t_k), D/A
    written at t_k and held while the plant integrates one period."""
    counts = law.update(setpoint, measured_q)
    plant.set_inputs(servo_voltage=[K_DAC * float(c) for c in counts], servo_enable=True)
    plant.step(period_ms / 1000.0)
    return counts


@dataclass(frozen=True)
class DirectResult:
    t: np.ndarray             # (n,) s, cycle times
    q_measured: np.ndarray    # (n, 3) at t_k, as the controller saw them
    q_true: np.ndarray        # (n, 3) plant truth at t_k
    servo_counts: np.ndarray  # (n, 3) written at t_k
    current: np.ndarray       # (n, 3) plant truth at t_k
    energy_total: np.ndarray  # (n + 1,) plant truth at t_k, and at the end
    overcurrent: bool         # the amplifier current limit was reached at a cycle time


def direct_closed_loop(setpoints, plant, law, period_ms: int = 10, quantize: bool = True,
                       q_known: Sequence[float] | None = None,
                       compiled: bool | None = None) -> DirectResult:
    """The closed-loop model without the I/O emulation: the law and a Plant
    (already reset to its start posture, at rest) under the cycle convention.

    :param setpoints: (n, 3) joint angle setpoints, row k for cycle k.
    :param quantize: measure through the encoder model (as the controller
        does) rather than the plant's exact joint angles.
    :param q_known: the posture the encoders are zeroed at (the lockstep
        runner's q_start; default: the plant's joint angles now).
    :param compiled: run the cycles in C (:mod:`station.direct_loop`, the
        same results to the last bit); None (default) when the law is a
        PiLaw and the loop can be built, False for the Python loop below (the
        reference), True to insist.
    """
    sp = np.asarray(setpoints, dtype=float)
    if sp.ndim != 2 or sp.shape[1] != 3 or not np.all(np.isfinite(sp)):
        raise UserError(f"setpoints: expected a finite (n, 3) array, got shape {sp.shape}")
    K_DAC = calibration(plant.robot).K_DAC
    o = plant.outputs()
    q0 = o.q if q_known is None else np.asarray(q_known, dtype=float)
    enc = EncoderModel(plant.robot, q0, o.motor_angle) if quantize else None
    # one FMI call per cycle for what the loop needs (overcurrent is latched:
    # read once at the end)
    probe = plant.probe([f"q[{j}]" for j in (1, 2, 3)] + [f"motor_angle[{j}]" for j in (1, 2, 3)]
                        + [f"current[{j}]" for j in (1, 2, 3)] + ["energy_total"])
    n = len(sp)
    qm = np.empty((n, 3)); qt = np.empty((n, 3)); cur = np.empty((n, 3))
    counts = np.empty((n, 3), dtype=np.int64); energy = np.empty(n + 1)
    t = np.arange(n) * period_ms / 1000.0
    if _use_compiled(law, plant, compiled):
        from station import direct_loop

        direct_loop.run(np.ascontiguousarray(sp), plant, law, period_ms, K_DAC, enc,
                        probe.value_references, qm, qt, counts, cur, energy)
        return DirectResult(t, qm, qt, counts, cur, energy, bool(plant.outputs().overcurrent))
    v = probe.read()
    for k in range(n):
        qt[k] = v[0:3]
        cur[k] = v[6:9]
        energy[k] = v[9]
        qm[k] = enc.measured(v[3:6]) if enc is not None else v[0:3]
        counts[k] = closed_loop_cycle(law, plant, sp[k], qm[k], period_ms, K_DAC)
        v = probe.read()
    energy[n] = v[9]
    return DirectResult(t, qm, qt, counts, cur, energy, bool(plant.outputs().overcurrent))


def _use_compiled(law, plant, compiled: bool | None) -> bool:
    if compiled is False:
        return False
    from station import direct_loop

    if not direct_loop.supports(law, plant):
        if compiled:
            raise UserError(f"the compiled loop runs the PI law on a Plant only, not "
                            f"{type(law).__name__} on {type(plant).__name__}")
        return False
    # insisting: direct_loop.run raises CompiledLoopError if it cannot be built
    return True if compiled else direct_loop.available()
