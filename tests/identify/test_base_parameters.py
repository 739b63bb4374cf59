"""The standard and base parameters of the torque balance, against pinocchio's
inverse dynamics (an independent implementation) and the physics of a
consistent rigid body."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from planner.identify.base_parameters import (base_structure, motor_regressor, standard_names,
                                              standard_vector)
from planner.identify.fit import consistent, physical
from robot_model.parameters import inertia_matrix, load_robot
from robot_model.pinocchio_model import PinocchioArm, build_model

V15 = load_robot("v15")


def _states(n=20, seed=3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(V15.joint_min, V15.joint_max), rng.normal(0, 1, 3), rng.normal(0, 3, 3)


def test_the_regressor_is_the_motor_torque_balance():
    """Y theta = T^T rnea(q, qd, qdd) + J_a dw/dt + friction, motor by motor."""
    arm = PinocchioArm(V15)
    model = build_model(V15)
    data = model.createData()
    T = np.asarray(V15.drives.motor_to_joint, float)
    theta = standard_vector(V15)
    mu, kf, kf2 = V15.friction.active()
    for q, qd, qdd in _states():
        wd, w = np.linalg.solve(T, qdd), np.linalg.solve(T, qd)
        row = motor_regressor(model, data, T, q, qd, qdd, wd, w)
        expected = (T.T @ arm.rnea(q, qd, qdd) + V15.drives.J_a * wd
                    + mu * np.sign(w) + kf * w + kf2 * w ** 2 * np.sign(w))
        np.testing.assert_allclose(row @ theta, expected, rtol=1e-9, atol=1e-9)


def test_the_base_parameters_give_every_torque_of_any_arm():
    """For arbitrary standard parameters (not only the nominal robot's), the
    independent columns times the base parameters are the whole balance."""
    st = base_structure("v15")
    assert st.size == 25 and len(st.never) + len(st.dependent) + st.size == 42
    model = build_model(V15)
    data = model.createData()
    T = np.asarray(V15.drives.motor_to_joint, float)
    rng = np.random.default_rng(7)
    for q, qd, qdd in _states(seed=11):
        theta = rng.normal(0, 1, 42)
        wd, w = np.linalg.solve(T, qdd), np.linalg.solve(T, qd)
        row = motor_regressor(model, data, T, q, qd, qdd, wd, w)
        np.testing.assert_allclose(row[:, st.independent] @ st.base(theta), row @ theta,
                                   rtol=1e-7, atol=1e-7)


def test_what_cannot_be_identified_is_named():
    st = base_structure("v15")
    text = "\n".join(st.unidentifiable())
    # link 1 only turns about the vertical axis; link 3's mass weighs with link 2's first moment
    assert "link1.m: moves no motor" in text
    assert any(n.startswith("link2.mc_x: ") and "link3.m" in n for n in st.unidentifiable())
    assert "link3.m + 1.66667 link2.mc_x" in st.base_names()
    assert set(standard_names()) == set(st.names)


def test_the_consistent_robot_is_a_rigid_body_with_the_estimated_base_parameters():
    """A drawn consistent arm: its base parameters, projected, come back as a
    physically consistent arm (positive masses, pseudo-inertias positive
    definite) with the same base parameters."""
    st = base_structure("v15")
    links = V15.links
    rng = np.random.default_rng(5)
    truth = standard_vector(V15)
    for L in range(3):
        I = inertia_matrix(links.inertia[L]) * rng.uniform(0.8, 1.2)
        c = np.asarray(links.com[L], float) + rng.uniform(-0.02, 0.02, 3)
        truth[10 * L:10 * L + 10] = pin.Inertia(float(links.mass[L]) * rng.uniform(0.8, 1.2), c,
                                               I).toDynamicParameters()
    beta = st.base(truth)
    cov = np.diag((1e-4 * np.maximum(np.abs(beta), 1e-3)) ** 2)
    theta, misfit, _ = consistent(st, beta, cov, standard_vector(V15))
    assert misfit < 0.1
    np.testing.assert_allclose(st.base(theta), beta, rtol=1e-3, atol=1e-6)
    p = physical(theta)
    for L in range(3):
        m, c, six = p["mass"][L], np.asarray(p["com"][L]), p["inertia"][L]
        Ic = inertia_matrix(six)
        Sigma = 0.5 * np.trace(Ic) * np.eye(3) - Ic
        J = np.block([[Sigma + m * np.outer(c, c), m * c[:, None]],
                      [m * c[None, :], np.array([[m]])]])
        assert m > 0 and np.linalg.eigvalsh(J).min() > 0, L
