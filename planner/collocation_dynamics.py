"""The robots' dynamics and drives written symbolically (CasADi), for the
collocation method's NLP.

- :func:`rnea_function`: joint torques tau(q, qd, qdd) of a three-joint robot
  by recursive Newton-Euler in body frames, from the same robots.toml entries
  as the plant and pinocchio (joint placements xyz/rpy, revolute about each
  joint frame's z, link masses, mass centres and inertias, gravity). The
  tests hold it to pinocchio's RNEA to 1e-9 at random states.
- :class:`SymbolicDrives`: plant.md's drive equations of
  :mod:`planner.drive_model` on one sample (motor speed, motor torque,
  armature current, supply power), with the motor-side friction's sign
  replaced by the smooth ``x / sqrt(x^2 + eps^2)``; ``eps = 0`` is the exact
  sign (used only to evaluate, never inside the NLP).

>>> import numpy as np
>>> from robot_model.parameters import load_robot
>>> f = rnea_function(load_robot("three-link"))
>>> float(np.abs(np.asarray(f(np.zeros(3), np.zeros(3), np.zeros(3)))).max())
0.0
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.drive_model import DriveModel
from robot_model.parameters import Robot, inertia_matrix

__all__ = ["SymbolicDrives", "rnea_function", "rnea_symbolic", "rpy_rotation", "smooth_sign"]


def rpy_rotation(rpy) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll): fixed axes X, then Y, then Z (robots.toml)."""
    r, p, y = (float(v) for v in rpy)
    cx, sx, cy, sy, cz, sz = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _rz(q):
    c, s = ca.cos(q), ca.sin(q)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def rnea_symbolic(robot: Robot, q, qd, qdd):
    """Joint torques (3-vector expression) for symbolic q, qd, qdd.

    Frame i's rotation relative to its parent is R_i = R_rpy,i Rz(q_i), its
    origin at p_i (parent axes). Forward: angular velocity and acceleration
    and the linear acceleration of each frame origin, in body axes, the base
    accelerating at -gravity (gravity as an inertial force); backward: the
    force and moment each joint transmits, tau_i their z component."""
    kin, links = robot.kinematics, robot.links
    n = 3
    z = ca.DM([0.0, 0.0, 1.0])
    R, p = [], []
    for i in range(n):
        R.append(ca.mtimes(ca.DM(rpy_rotation(kin.joint_rpy[i])), _rz(q[i])))
        p.append(ca.DM(np.asarray(kin.joint_xyz[i], float)))
    w = ca.DM.zeros(3)
    wd = ca.DM.zeros(3)
    a = -ca.DM(np.asarray(robot.gravity, float))
    F, N, c = [], [], []
    for i in range(n):
        Rt = R[i].T
        a = ca.mtimes(Rt, a + ca.cross(wd, p[i]) + ca.cross(w, ca.cross(w, p[i])))
        w_new = ca.mtimes(Rt, w) + z * qd[i]
        wd = ca.mtimes(Rt, wd) + ca.cross(ca.mtimes(Rt, w), z * qd[i]) + z * qdd[i]
        w = w_new
        ci = ca.DM(np.asarray(links.com[i], float))
        Ic = ca.DM(inertia_matrix(links.inertia[i]))
        m = float(links.mass[i])
        ac = a + ca.cross(wd, ci) + ca.cross(w, ca.cross(w, ci))
        F.append(m * ac)
        N.append(ca.mtimes(Ic, wd) + ca.cross(w, ca.mtimes(Ic, w)))
        c.append(ci)
    tau = [None] * n
    f_next = ca.DM.zeros(3)
    n_next = ca.DM.zeros(3)
    for i in reversed(range(n)):
        if i + 1 < n:
            fc = ca.mtimes(R[i + 1], f_next)
            nc = ca.mtimes(R[i + 1], n_next) + ca.cross(p[i + 1], fc)
        else:
            fc = ca.DM.zeros(3)
            nc = ca.DM.zeros(3)
        f_i = F[i] + fc
        n_i = N[i] + ca.cross(c[i], F[i]) + nc
        tau[i] = n_i[2]
        f_next, n_next = f_i, n_i
    return ca.vertcat(*tau)


def rnea_function(robot: Robot) -> ca.Function:
    """CasADi Function ``tau = f(q, qd, qdd)`` of a three-joint robot."""
    q, qd, qdd = ca.SX.sym("q", 3), ca.SX.sym("qd", 3), ca.SX.sym("qdd", 3)
    return ca.Function("rnea", [q, qd, qdd], [rnea_symbolic(robot, q, qd, qdd)],
                       ["q", "qd", "qdd"], ["tau"])


def smooth_sign(x, eps: float):
    """x / sqrt(x^2 + eps^2) (the sign itself for eps = 0)."""
    if eps == 0.0:
        return ca.sign(x)
    return x / ca.sqrt(x * x + eps * eps)


class SymbolicDrives(DriveModel):
    """plant.md's drive equations on one sample, symbolically: the numeric
    :class:`planner.drive_model.DriveModel`'s figures, with casadi
    expressions in place of its sampled arrays."""

    def __init__(self, robot: Robot) -> None:
        super().__init__(robot)
        self.tau_mu, self.K_f, self.K_f2 = (np.asarray(v, float) for v in robot.friction.active())

    def motor(self, qd, qdd, tau_joint, eps: float, sign=None):
        """(omega_a, tau_m, i_a) for one sample; friction's sign smoothed by
        eps, or given (``sign``: an expression, each motor's -1, 0 or 1)."""
        omega = ca.mtimes(ca.DM(self.Tinv), qd)
        omegadot = ca.mtimes(ca.DM(self.Tinv), qdd)
        s = smooth_sign(omega, eps) if sign is None else sign
        friction = (ca.DM(self.tau_mu) * s + ca.DM(self.K_f) * omega
                    + ca.DM(self.K_f2) * omega * omega * s)
        tau_m = ca.DM(self.J_a) * omegadot + ca.mtimes(ca.DM(self.T.T), tau_joint) + friction
        return omega, tau_m, tau_m / ca.DM(self.K_m)

    def voltage_pieces(self, omega, i):
        """Expressions each at most V_cc when the supply can drive the
        sample: +-(R_a i + K_m omega) +- R_Tr i, the four signs of
        :func:`planner.drive_model.voltage_headroom`'s absolute values (two
        when the amplifier has no drop of its own)."""
        arm = ca.DM(self.R_a) * i + ca.DM(self.K_m) * omega
        if not np.any(self.R_Tr):
            return [arm, -arm]
        drop = ca.DM(self.R_Tr) * i
        return [arm + drop, arm - drop, -arm + drop, -arm - drop]

    def power_pieces(self, omega, i):
        """Expressions whose maximum (with 0) is each drive's positive supply
        power: linear amplifier E |i| + K_m omega i as max(E i, -E i) + K_m
        omega i (two pieces), PWM R i^2 + K_m omega i (one piece)."""
        back = ca.DM(self.K_m) * omega * i
        if self.amplifier == "linear":
            return [self.E * i + back, -self.E * i + back]
        return [ca.DM(self.R) * i * i + back]
