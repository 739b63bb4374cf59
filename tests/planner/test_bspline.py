"""Phase-space B-splines: basis, phantom and axis-point vertices, time along
the curve, the L'Hopital limit, accelerations, validity, time scaling and
resampling."""

import numpy as np
import pytest

from planner.bspline import BASIS, PhaseCurve, PhaseTrajectory, basis, expand_vertices
from planner.problem import load_problem

V15_J2 = [(-0.7853, 0.0), (-0.9817, -0.1), (-1.178, -0.1), (-1.3744, -0.1), (-1.5708, 0.0),
          (-1.3744, 0.1), (-1.178, 0.1), (-0.9817, 0.1), (-0.7853, 0.0)]


def curve_point(c, seg, u):
    th, td = c.point(seg, u)
    return np.array([th, td])


def second_derivative(c, seg, u):
    d2th = np.polyval(np.polyder(c.theta[seg][::-1], 2), u)
    d2td = np.polyval(np.polyder(c.thetadot[seg][::-1], 2), u)
    return np.array([d2th, d2td])


def test_basis_is_a_partition_of_unity():
    u = np.linspace(0, 1, 101)
    b = basis(u)
    np.testing.assert_allclose(b.sum(axis=0), 1.0, atol=1e-15)
    assert np.all(b >= 0)


def test_power_basis_matrix_matches_the_basis_functions():
    u = np.linspace(0, 1, 11)
    powers = np.stack([u**k for k in range(4)])          # (4, N)
    # BASIS columns multiply V_{i-3}..V_i, i.e. b3, b2, b1, b0
    np.testing.assert_allclose(BASIS.T @ powers, basis(u)[::-1], atol=1e-15)


def test_phantom_vertices_interpolate_the_ends_with_zero_curvature():
    user = [(0.0, 0.5), (0.3, 0.9), (0.7, 0.6), (1.0, 0.4)]       # not at rest
    c = PhaseCurve.from_vertices(user)
    np.testing.assert_allclose(curve_point(c, 0, 0.0), user[0], atol=1e-15)
    np.testing.assert_allclose(curve_point(c, c.n_segments - 1, 1.0), user[-1], atol=1e-15)
    np.testing.assert_allclose(second_derivative(c, 0, 0.0), 0.0, atol=1e-14)
    np.testing.assert_allclose(second_derivative(c, c.n_segments - 1, 1.0), 0.0, atol=1e-14)
    # the end tangent runs along V_1 - V_0
    dth, dtd = c.derivatives(0, 0.0)
    t = np.subtract(user[1], user[0])
    assert dth * t[1] - dtd * t[0] == pytest.approx(0.0, abs=1e-14)


def test_rest_ends_and_crossings_are_met_at_right_angles():
    c = PhaseCurve.from_vertices(V15_J2)
    full, idx = expand_vertices(V15_J2)
    axis = [i for i, v in zip(idx, V15_J2) if v[1] == 0.0]
    assert len(axis) == 3                                   # start, crossing, end
    for i in axis:
        seg, u = (i - 1, 0.0) if i - 1 < c.n_segments else (c.n_segments - 1, 1.0)
        np.testing.assert_allclose(curve_point(c, seg, u), full[i], atol=1e-14)
        dth, dtd = c.derivatives(seg, u)
        assert abs(dth) < 1e-14 and abs(dtd) > 1e-3          # vertical tangent
        np.testing.assert_allclose(second_derivative(c, seg, u), 0.0, atol=1e-13)
    # the segment after the crossing starts with the slope and curvature the
    # one before ends with
    j = axis[1] - 1
    np.testing.assert_allclose(c.derivatives(j - 1, 1.0), c.derivatives(j, 0.0), atol=1e-14)
    np.testing.assert_allclose(second_derivative(c, j - 1, 1.0), second_derivative(c, j, 0.0),
                               atol=1e-13)


def test_time_at_constant_speed():
    c = PhaseCurve.from_vertices([(0.0, 0.5), (0.4, 0.5), (0.8, 0.5), (1.2, 0.5)])
    assert c.duration == pytest.approx(1.2 / 0.5, rel=1e-12)


def test_time_and_acceleration_on_an_exponential_trajectory():
    # vertices on thetadot = k theta: the curve stays on that line, so
    # t = ln(theta_end / theta_start) / k and thetaddot = k^2 theta
    k = 0.7
    th = np.linspace(1.0, 3.0, 6)
    c = PhaseCurve.from_vertices(np.column_stack([th, k * th]))
    assert c.duration == pytest.approx(np.log(3.0) / k, rel=1e-10)
    seg = np.arange(c.n_segments)
    u = np.full(seg.size, 0.37)
    theta, _ = c.point(seg, u)
    np.testing.assert_allclose(c.acceleration(seg, u), k * k * theta, rtol=1e-10)


def test_lhopital_limit_against_the_numerical_limit():
    # vertices mirrored across the axis about a crossing vertex (the pattern of
    # planner.md's V15 table): vertical tangent with curvature at u = 0
    seg_vertices = np.array([(-1.3744, -0.1), (-1.5708, 0.0), (-1.3744, 0.1), (-1.178, 0.1)])
    c = PhaseCurve(np.vstack([seg_vertices]))
    a1 = c.thetadot[0][1]
    b2 = c.theta[0][2]
    assert c.thetadot[0][0] == pytest.approx(0.0, abs=1e-15)
    assert c.theta[0][1] == pytest.approx(0.0, abs=1e-15)
    assert c.axis_limit(0, 0) == pytest.approx(a1 / (2 * b2), rel=1e-12)
    u = 1e-7
    dth, _ = c.derivatives(0, u)
    _, td = c.point(0, u)
    assert c.axis_limit(0, 0) == pytest.approx(td / dth, rel=1e-5)
    # the time integrand is finite there and equals the reciprocal
    assert c.dt_du(0, 0.0) == pytest.approx(2 * b2 / a1, rel=1e-12)


def test_zero_curvature_axis_point_limit_is_infinite_and_time_stays_finite():
    c = PhaseCurve.from_vertices([(0.0, 0.0), (0.1, 0.2), (0.3, 0.3), (0.4, 0.0)])
    assert c.axis_limit(0, 0) == np.inf
    assert c.dt_du(0, 0.0) == pytest.approx(0.0, abs=1e-12)
    assert c.dt_du(0, 1e-4) == pytest.approx(c.dt_du(0, 0.0), abs=1e-3)
    assert np.isfinite(c.duration) and c.duration > 0


def test_motion_against_velocity_sign_is_invalid():
    # thetadot > 0 while theta decreases
    c = PhaseCurve.from_vertices([(1.0, 0.5), (0.8, 0.5), (0.6, 0.5), (0.4, 0.5)])
    assert any("against the sign" in p for p in c.problems())


def test_axis_end_without_right_angle_is_invalid():
    # raw vertices, no inserted vertex: ends on the axis with a slanted tangent
    full = np.array([(-0.1, -0.2), (0.0, 0.0), (0.1, 0.2), (0.3, 0.3), (0.5, 0.3)])
    assert any("right angle" in p for p in PhaseCurve(full).problems())


def test_planner_tables_are_valid_motions():
    for name in ("three-link", "v15-pick-place"):
        traj = load_problem(name).initial_phase()
        assert traj.problems() == []
    own = load_problem("v15-pick-place").initial_phase().own_durations
    assert np.all((own > 15.0) & (own < 25.0))     # the table was made for about 20 s


def test_time_scaling_to_the_prescribed_time():
    p = load_problem("v15-pick-place")
    traj = p.initial_phase()
    assert traj.duration == 20.0
    f = traj.scale_factors()
    np.testing.assert_allclose(f, 20.0 / traj.own_durations)
    t = np.linspace(0, 20.0, 40001)
    s = traj.sample(t)
    np.testing.assert_allclose(s.q[0], p.q_start, atol=1e-12)
    np.testing.assert_allclose(s.q[-1], p.q_end, atol=1e-9)
    # velocities divided by the same factor: they still integrate to the motion
    travelled = np.trapezoid(s.qd, t, axis=0)
    np.testing.assert_allclose(travelled, s.q[-1] - s.q[0], atol=2e-4)
    # joint 2 goes up to the crossing and back
    assert s.q[:, 1].min() == pytest.approx(-1.5708, abs=1e-6)


def test_resampling_at_the_controller_period():
    traj = load_problem("v15-pick-place").initial_phase()
    sp = traj.setpoints(0.01)
    assert sp.t.size == 2001
    np.testing.assert_allclose(np.diff(sp.t), 0.01, atol=1e-12)
    f = traj.scale_factors()
    tt, th, td, _ = traj.curves[0].timeline
    np.testing.assert_allclose(sp.q[:, 0], np.interp(sp.t, f[0] * tt, th), atol=0)
    np.testing.assert_allclose(sp.qd[:, 0], np.interp(sp.t, f[0] * tt, td / f[0]), atol=0)


def test_a_joint_that_does_not_move():
    c = PhaseCurve.from_vertices([(0.5, 0.0), (0.5, 0.0)])
    assert c.stationary and c.duration == 0.0 and c.problems() == []
    moving = PhaseCurve.from_vertices([(0.0, 0.0), (0.5, 0.4), (1.0, 0.0)])
    s = PhaseTrajectory((moving, c)).sample([0.0, 1.0])
    assert np.all(s.q[:, 1] == 0.5) and np.all(s.qd[:, 1] == 0.0)
