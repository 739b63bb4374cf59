"""The drive equations of plant.md, vectorised over trajectory samples.

Per joint, on the motor shaft (omega_a = T^-1 qd, T = drives.motor_to_joint):

    tau_m = J_a omegadot_a + T^T tau_joint + friction(omega_a)
    i_a   = tau_m / K_m
    v_a   = (R_a + R_Tr) i_a + K_m omega_a          PWM amplifier (R_Tr constant)
    v_a   = E sgn(i_a) + K_m omega_a                linear amplifier: R_Tr = (E - i_a R_a)/i_a
    p     = v_a i_a

Energies (J), each integrated over the samples by the trapezoidal rule (a
sample time given twice, as the energy models do at the knots of a spline
whose acceleration jumps there, integrates the jump exactly):

- ``supply``: integral of the positive part of p, summed over joints (the
  drive cannot store returned energy) - the planner's energy;
- ``net``: integral of p, signed;
- ``copper``: integral of i_a^2 (R_a + R_Tr) (for the linear amplifier, whose
  R_Tr entry is 0, the armature loss alone);
- ``measured``: the real-robot experiment's formula, integral of
  max(0, K_m i_a omega_a) + i_a^2 (R_a + R_Tr);
- ``quiescent``: V_cc * I_quiescent per drive over the motion (separate; not in
  ``supply``, as in the FMU's ``energy_total``).

>>> from robot_model.parameters import load_robot
>>> import numpy as np
>>> dm = DriveModel(load_robot("v15"))
>>> r = dm.run(np.array([0.0, 1.0]), np.zeros((2, 3)), np.zeros((2, 3)), np.full((2, 3), 0.0))
>>> r.supply_J
0.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_model.parameters import Robot

__all__ = ["DriveModel", "DriveRun", "MEASURES", "seed_power", "supply_power", "trapezoid",
           "voltage_headroom"]

MEASURES = ("supply", "net", "copper", "measured")


def supply_power(current, omega, K_m, R) -> np.ndarray:
    """max(0, R i^2 + K_m i omega) per sample and joint: the drive's supply
    power (the one energy's integrand).

    >>> float(supply_power([[2.0]], [[100.0]], [0.29], [3.0])[0, 0])
    70.0
    >>> float(supply_power([[2.0]], [[-100.0]], [0.29], [3.0])[0, 0])   # returned: not stored
    0.0
    """
    i = np.asarray(current, float)
    w = np.asarray(omega, float)
    return np.maximum(0.0, i * i * np.asarray(R) + np.asarray(K_m) * i * w)


def seed_power(current, omega, K_m, R) -> np.ndarray:
    """max(0, K_m i omega) + i^2 R per sample and joint: the seed's formula,
    which charges the copper loss also while the drive regenerates.

    >>> float(seed_power([[2.0]], [[-100.0]], [0.29], [3.0])[0, 0])
    12.0
    """
    i = np.asarray(current, float)
    w = np.asarray(omega, float)
    return np.maximum(0.0, np.asarray(K_m) * i * w) + i * i * np.asarray(R)


def voltage_headroom(current, omega, K_m, R_a, R_Tr, V_cc) -> np.ndarray:
    """V_cc - |R_a i + K_m omega| - R_Tr |i| per sample and joint: what the
    supply has left after the armature's voltage (back-EMF and resistive
    drop) and the amplifier's own drop; negative where the drive cannot be
    driven as asked (planner.constraints: the supply-voltage constraint).

    >>> float(voltage_headroom([[2.0]], [[60.0]], [0.4], [2.0], [0.0], 24.0)[0, 0])
    -4.0
    """
    i = np.asarray(current, float)
    w = np.asarray(omega, float)
    return (float(V_cc) - np.abs(np.asarray(R_a) * i + np.asarray(K_m) * w)
            - np.asarray(R_Tr) * np.abs(i))


def trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    """Trapezoidal integral of samples y (N, ...) over t (N,), summed over the rest."""
    if t.size < 2:
        return 0.0
    dt = np.diff(t)
    yy = y.reshape(y.shape[0], -1).sum(axis=1)
    return float(np.dot(dt, 0.5 * (yy[1:] + yy[:-1])))


@dataclass(frozen=True)
class DriveRun:
    """The drive quantities at every sample and their energies."""

    omega: np.ndarray      # (N, J) motor speeds
    torque: np.ndarray     # (N, J) motor torques tau_m
    current: np.ndarray    # (N, J) armature currents
    voltage: np.ndarray    # (N, J) armature voltages v_a
    power: np.ndarray      # (N, J) supply power p
    supply_J: float
    net_J: float
    copper_J: float
    measured_J: float
    quiescent_J: float
    supply_per_joint_J: np.ndarray
    copper_per_joint_J: np.ndarray

    def energy(self, measure: str = "supply") -> float:
        if measure not in MEASURES:
            raise ValueError(f"energy measure {measure!r} is not one of {', '.join(MEASURES)}")
        return getattr(self, f"{measure}_J")

    @property
    def peak_torque(self) -> float:
        return float(np.max(np.abs(self.torque))) if self.torque.size else 0.0

    @property
    def peak_current(self) -> float:
        return float(np.max(np.abs(self.current))) if self.current.size else 0.0


class DriveModel:
    """The drives of one robot (PWM or linear amplifiers)."""

    def __init__(self, robot: Robot) -> None:
        d = robot.drives
        self.robot = robot
        self.amplifier = d.amplifier
        self.T = np.asarray(d.motor_to_joint, float)
        self.Tinv = np.linalg.inv(self.T)
        self.J_a = np.asarray(d.J_a, float)
        self.K_m = np.asarray(d.K_m, float)
        self.R = np.asarray(d.R_a, float) + np.asarray(d.R_Tr, float)
        self.R_a = np.asarray(d.R_a, float)
        self.R_Tr = np.asarray(d.R_Tr, float)
        self.E = float(d.V_cc)
        self.quiescent_W = float(d.V_cc * d.I_quiescent) * self.J_a.size
        self.friction = robot.friction

    def headroom(self, run: "DriveRun") -> np.ndarray:
        """:func:`voltage_headroom` along a run (N, J)."""
        return voltage_headroom(run.current, run.omega, self.K_m, self.R_a, self.R_Tr, self.E)

    def motor_torque(self, qd: np.ndarray, qdd: np.ndarray, tau_joint: np.ndarray):
        """(omega_a, tau_m) for joint speeds, accelerations and torques (N, J)."""
        omega = qd @ self.Tinv.T
        omegadot = qdd @ self.Tinv.T
        tau_m = self.J_a * omegadot + tau_joint @ self.T + self.friction.torque(omega)
        return omega, tau_m

    def run(self, t: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
            tau_joint: np.ndarray) -> DriveRun:
        """Drive quantities and energies along the samples at times t."""
        omega, tau_m = self.motor_torque(qd, qdd, tau_joint)
        i = tau_m / self.K_m
        if self.amplifier == "linear":
            v = self.E * np.sign(i) + self.K_m * omega
        else:
            v = self.R * i + self.K_m * omega
        p = v * i
        copper = i * i * self.R
        measured = seed_power(i, omega, self.K_m, self.R)
        pos = np.maximum(0.0, p)
        per_joint = np.array([trapezoid(pos[:, j], t) for j in range(pos.shape[1])])
        copper_joint = np.array([trapezoid(copper[:, j], t) for j in range(pos.shape[1])])
        duration = float(t[-1] - t[0]) if t.size else 0.0
        return DriveRun(
            omega=omega, torque=tau_m, current=i, voltage=v, power=p,
            supply_J=float(per_joint.sum()), net_J=trapezoid(p, t),
            copper_J=trapezoid(copper, t), measured_J=trapezoid(measured, t),
            quiescent_J=self.quiescent_W * duration, supply_per_joint_J=per_joint,
            copper_per_joint_J=copper_joint,
        )
