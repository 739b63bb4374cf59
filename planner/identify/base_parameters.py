"""The standard parameters of the arm's dynamics on the motor shafts and the
base parameters the currents can tell.

Per motor j, the torque balance is linear in 42 standard parameters
(plant.md, "Drives"; pinocchio's joint torque regressor Y for the links)::

    K_m,j i_j = [T^T Y(q, qd, qdd)]_j pi + J_a,j dw_j/dt
                + tau_mu,j sgn w_j + K_f,j w_j + K_f2,j w_j^2 sgn w_j

``pi`` the ten inertial parameters of each link (pinocchio's order: m,
m c_x, m c_y, m c_z, then the inertia about the body frame's origin I_xx,
I_xy, I_yy, I_xz, I_yz, I_zz), ``J_a`` the rotor inertias, then the nine
friction figures. Not every column is independent of the others: some never
move a motor (link 1's mass and first moments: joint 1 is vertical), others
move it only together (link 3's mass with link 2's first moment along the
link, at the lever of joint 3's offset; rotor 1 with link 1's inertia about
its axis). :class:`BaseStructure` finds them numerically, as the
regressor's column space at random states: QR with column pivoting on the
column-scaled stack, rank by a relative tolerance, each dependent column a
linear combination of the independent ones. A base parameter is an
independent column's parameter plus its combination of the dependent ones
(``beta = theta_b + K theta_d``); every torque of the model is a function of
the base parameters alone, so they are what the fit estimates and what
energy predictions depend on.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin
import scipy.linalg

from robot_model.parameters import inertia_matrix, load_robot
from robot_model.pinocchio_model import build_model

__all__ = ["LINK_KEYS", "BaseStructure", "base_structure", "standard_names", "standard_vector"]

LINK_KEYS = ("m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz")
FRICTION_KEYS = ("tau_mu", "K_f", "K_f2")
RANK_TOL = 1e-9          # relative to the largest diagonal element of R
STATES = 400             # random states for the column space


def standard_names(n: int = 3) -> list[str]:
    names = [f"link{L + 1}.{k}" for L in range(n) for k in LINK_KEYS]
    names += [f"J_a{j + 1}" for j in range(n)]
    names += [f"{k}{j + 1}" for j in range(n) for k in FRICTION_KEYS]
    return names


def standard_vector(robot) -> np.ndarray:
    """The 42 standard parameters of a robot (its active friction model)."""
    robot = load_robot(robot) if isinstance(robot, str) else robot
    links = robot.links
    pi = np.concatenate([pin.Inertia(float(links.mass[j]), np.asarray(links.com[j], float),
                                     inertia_matrix(links.inertia[j])).toDynamicParameters()
                         for j in range(3)])
    tau_mu, K_f, K_f2 = robot.friction.active()
    friction = np.column_stack([tau_mu, K_f, K_f2]).reshape(-1)
    return np.concatenate([pi, np.asarray(robot.drives.J_a, float), friction])


def motor_regressor(model, data, T, q, qd, qdd, wd, w) -> np.ndarray:
    """(3, 42) rows of the motor torque balance at one state (``wd``, ``w``
    the motor accelerations and speeds)."""
    Y = pin.computeJointTorqueRegressor(model, data, q, qd, qdd)
    row = np.zeros((3, 42))
    row[:, :30] = T.T @ Y
    row[:, 30:33] = np.diag(wd)
    s = np.sign(w)
    for j in range(3):
        row[j, 33 + 3 * j:36 + 3 * j] = (s[j], w[j], w[j] ** 2 * s[j])
    return row


@dataclass(frozen=True)
class BaseStructure:
    """Which combinations of the standard parameters the torque balance can
    tell: ``independent`` columns, ``dependent`` ones, ``K`` (independent x
    dependent): a dependent column equals the independent columns times its
    column of K, so beta = theta[independent] + K theta[dependent]."""

    names: tuple[str, ...]            # the 42 standard names
    independent: np.ndarray
    dependent: np.ndarray
    K: np.ndarray
    never: tuple[str, ...]            # standard parameters that move no motor at all

    @property
    def size(self) -> int:
        return len(self.independent)

    def base(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, float)
        return theta[self.independent] + self.K @ theta[self.dependent]

    def base_names(self) -> list[str]:
        """Each base parameter as its combination of standard ones
        ('link2.mc_x + 0.6 link3.m')."""
        out = []
        for i, col in enumerate(self.independent):
            terms = [self.names[col]]
            for k, d in enumerate(self.dependent):
                c = self.K[i, k]
                if abs(c) > 1e-9:
                    terms.append(f"{'-' if c < 0 else '+'} {abs(c):.6g} {self.names[d]}")
            out.append(" ".join(terms).replace(" + 1 ", " + ").replace(" - 1 ", " - "))
        return out

    def unidentifiable(self) -> list[str]:
        """The standard parameters not identifiable on their own, and why."""
        out = [f"{n}: moves no motor at all (link 1 turns only about the vertical joint 1; "
               "link 2's mass and first moment along joint 2's axis lie on that axis)"
               for n in self.never]
        for k, d in enumerate(self.dependent):
            if self.names[d] in self.never:
                continue
            partners = [self.names[self.independent[i]] for i in range(self.size)
                        if abs(self.K[i, k]) > 1e-9]
            out.append(f"{self.names[d]}: moves the motors only as "
                       f"{' and '.join(partners) or 'nothing'} do (counted in their base "
                       "parameters)")
        return out


@lru_cache(maxsize=8)
def _structure(robot_name: str) -> BaseStructure:
    return _compute(load_robot(robot_name))


def base_structure(robot) -> BaseStructure:
    if isinstance(robot, str):
        return _structure(robot)
    return _compute(robot)


def _compute(robot) -> BaseStructure:
    model = build_model(robot)
    data = model.createData()
    T = np.asarray(robot.drives.motor_to_joint, float)
    Tinv = np.linalg.inv(T)
    rng = np.random.default_rng(12345)
    lo = np.asarray(robot.postures.get("joint_min", [-np.pi] * 3), float)
    hi = np.asarray(robot.postures.get("joint_max", [np.pi] * 3), float)
    rows = []
    for _ in range(STATES):
        q = rng.uniform(lo, hi)
        qd = rng.normal(0.0, 1.0, 3)
        qdd = rng.normal(0.0, 3.0, 3)
        rows.append(motor_regressor(model, data, T, q, qd, qdd, Tinv @ qdd, Tinv @ qd))
    W = np.vstack(rows)
    norms = np.linalg.norm(W, axis=0)
    names = tuple(standard_names())
    moving = np.flatnonzero(norms > 1e-9 * norms.max())
    never = tuple(names[k] for k in range(len(names)) if k not in set(moving))
    Ws = W[:, moving] / norms[moving]
    _, R, perm = scipy.linalg.qr(Ws, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > RANK_TOL * d[0]))
    ind, dep = moving[perm[:rank]], moving[perm[rank:]]
    # W_dep = W_ind K (least squares on the exact relation, in scaled columns,
    # round-off below 1e-7 of a column's size dropped)
    Ks, *_ = np.linalg.lstsq(W[:, ind] / norms[ind], W[:, dep] / norms[dep], rcond=None)
    Ks[np.abs(Ks) < 1e-7] = 0.0
    K = Ks * norms[dep][None, :] / norms[ind][:, None]
    order = np.argsort(ind)
    return BaseStructure(names, np.asarray(ind)[order], np.asarray(dep), K[order], never)
