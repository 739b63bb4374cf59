"""Direct collocation (planner/collocation.py) and the symbolic model it
solves (planner/collocation_dynamics.py): the dynamics against pinocchio,
the drives against the numeric drive model, the single-link arm against its
bang-bang optima, the three-link arm against the inverse-dynamics evaluator,
and the command line. Coarse meshes keep it fast; the full targets are in
benchmarks/bench_collocation.py."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from robot_model.parameters import load_robot
from robot_model.pinocchio_model import PinocchioArm
from planner.collocation import (Collocation, _Model, bump_trajectory, snap_dwells,
                                 warp_trajectory)
from planner.collocation_dynamics import SymbolicDrives, rnea_function, rpy_rotation
from planner.drive_model import DriveModel
from planner.problem import load_problem


@pytest.mark.parametrize("name", ["three-link", "three-link-same-sense", "v15",
                                  "v15-mismatch"])
def test_symbolic_rnea_matches_pinocchio(name):
    robot = load_robot(name)
    f = rnea_function(robot)
    arm = PinocchioArm(robot)
    rng = np.random.default_rng(15)
    for _ in range(40):
        q, qd, qdd = rng.uniform(-3.0, 3.0, (3, 3))
        tau = np.asarray(f(q, qd, qdd)).ravel()
        np.testing.assert_allclose(tau, arm.rnea(q, qd, qdd), rtol=0, atol=1e-9)


def test_rpy_rotation_is_pinocchios():
    import pinocchio as pin

    rng = np.random.default_rng(3)
    for rpy in rng.uniform(-3, 3, (10, 3)):
        np.testing.assert_allclose(rpy_rotation(rpy), pin.rpy.rpyToMatrix(*rpy), atol=1e-14)


@pytest.mark.parametrize("name", ["three-link", "v15", "v15-improved-friction"])
def test_symbolic_drives_match_the_drive_model(name):
    """With eps = 0 (the exact sign) the symbolic drives give the numeric
    drive model's motor torque, current and positive supply power."""
    import casadi as ca

    robot = load_robot(name)
    sd, dm = SymbolicDrives(robot), DriveModel(robot)
    rng = np.random.default_rng(7)
    qd, qdd, tau = rng.uniform(-1, 1, (3, 20, 3))
    qd[3] = 0.0  # a sample at rest: sgn(0) = 0 in both
    x, y, z = ca.SX.sym("x", 3), ca.SX.sym("y", 3), ca.SX.sym("z", 3)
    omega, tau_m, i = sd.motor(x, y, z, 0.0)
    power = ca.fmax(0, ca.fmax(*sd.power_pieces(omega, i))) if len(
        sd.power_pieces(omega, i)) == 2 else ca.fmax(0, sd.power_pieces(omega, i)[0])
    f = ca.Function("f", [x, y, z], [tau_m, i, power])
    run = dm.run(np.linspace(0, 1, 20), qd, qdd, tau)
    for k in range(20):
        tm, ik, pk = (np.asarray(v).ravel() for v in f(qd[k], qdd[k], tau[k]))
        np.testing.assert_allclose(tm, run.torque[k], atol=1e-12)
        np.testing.assert_allclose(ik, run.current[k], atol=1e-12)
        np.testing.assert_allclose(pk, np.maximum(0.0, run.power[k]), atol=1e-9)


def test_snap_dwells_makes_slow_runs_rests():
    Q = np.array([[0.0, 0.001, 0.0015, 0.3, 0.8, 0.8]])
    V = np.array([[0.0, 1e-4, -1e-4, 0.5, 1e-5, 0.0]])
    Qs, Vs, runs = snap_dwells(Q, V, 1e-3, [0.0], [0.8])
    assert runs == 2
    np.testing.assert_array_equal(Vs[0], [0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    np.testing.assert_array_equal(Qs[0], [0.0, 0.0, 0.0, 0.3, 0.8, 0.8])
    # a single slow node is not a dwell
    _, _, runs = snap_dwells(np.array([[0.0, 0.5, 1.0]]), np.array([[0.0, 0.0, 0.0]]) + [[1, 0, 1]],
                             1e-3, [0.0], [1.0])
    assert runs == 0


def test_bumps_keep_the_end_states_and_vanish_at_zero():
    from planner.splines import c1_cubic
    from planner.trajectory import TimeDomainTrajectory

    tau = np.linspace(0.0, 1.0, 9)
    q = np.column_stack([np.sin(tau), tau ** 2])
    base = TimeDomainTrajectory(c1_cubic(tau, q, np.column_stack([np.cos(tau), 2 * tau])), 4.0)
    same = bump_trajectory(base, np.zeros((2, 3)))
    t = np.linspace(0.0, 4.0, 41)
    np.testing.assert_allclose(same.sample(t).q, base.sample(t).q, atol=1e-15)
    bumped = bump_trajectory(base, np.array([[0.1, -0.05, 0.02], [0.0, 0.0, 0.3]]))
    ends = np.array([0.0, 4.0])
    np.testing.assert_allclose(bumped.sample(ends).q, base.sample(ends).q, atol=1e-15)
    np.testing.assert_allclose(bumped.sample(ends).qd, base.sample(ends).qd, atol=1e-15)
    # in the middle of the motion the first bump is its full height, the others zero
    mid = bumped.sample([2.0]).q - base.sample([2.0]).q
    np.testing.assert_allclose(mid[0], [0.1 + 0.02, 0.3], atol=1e-12)


def test_warp_moves_the_path_in_time_and_keeps_the_end_states():
    from planner.splines import c1_cubic
    from planner.trajectory import TimeDomainTrajectory

    tau = np.linspace(0.0, 1.0, 9)
    q = np.column_stack([np.sin(tau), tau ** 2])
    base = TimeDomainTrajectory(c1_cubic(tau, q, np.column_stack([np.cos(tau), 2 * tau])), 4.0)
    t = np.linspace(0.0, 4.0, 41)
    same = warp_trajectory(base, np.zeros((2, 3)))
    np.testing.assert_allclose(same.sample(t).q, base.sample(t).q, atol=1e-15)
    a = np.array([[0.4, 0.0, 0.0], [0.0, -0.3, 0.1]])
    warped = warp_trajectory(base, a)
    ends = np.array([0.0, 4.0])
    np.testing.assert_allclose(warped.sample(ends).q, base.sample(ends).q, atol=1e-15)
    np.testing.assert_allclose(warped.sample(ends).qd, base.sample(ends).qd, atol=1e-15)
    # at the middle knot joint 1 is where the base is at w(0.5) = 0.5 + 0.4 / pi,
    # at speed qd(w) dw/dtau (cos(pi/2) = 0: dw/dtau = 1)
    w = 0.5 + 0.4 / np.pi
    at = base.sample([w * 4.0])
    got = warped.sample([2.0])
    np.testing.assert_allclose(got.q[0, 0], at.q[0, 0], atol=1e-12)
    np.testing.assert_allclose(got.qd[0, 0], at.qd[0, 0], atol=1e-12)
    # the path itself is kept: every angle of the warped joint is one of the base's
    assert base.sample(t).q[:, 0].min() - 1e-9 <= warped.sample(t).q[:, 0].min()
    assert warped.sample(t).q[:, 0].max() <= base.sample(t).q[:, 0].max() + 1e-9
    # a warp turning time back is refused
    assert warp_trajectory(base, np.array([[-1.5, 0.0, 0.0], [0.0, 0.0, 0.0]])) is None


def _coarse_start(p):
    """A coarse C1 trajectory through the plain cubic's samples: where the
    closed-loop polish's search is tried on the three-link's own (fast) model."""
    from planner.splines import c1_cubic
    from planner.trajectory import TimeDomainTrajectory

    cubic = p.initial_time_domain()
    tau = np.linspace(0.0, 1.0, 9)
    s = cubic.sample(tau * cubic.duration)
    return TimeDomainTrajectory(c1_cubic(tau, s.q, s.qd * cubic.duration), cubic.duration)


def test_polish_never_loses_and_keeps_the_end_states():
    from planner.evaluation import Evaluator

    p = load_problem("three-link")
    start = _coarse_start(p)
    ev = Evaluator(p)
    before = ev.evaluate(start)
    traj, after = Collocation(polish=60, polish_warp=30, polish_bumps=2)._polish(p, ev, start)
    assert after.admissible and after.cost < before.cost
    assert ev.evaluations <= 1 + 60 + 1
    ends = traj.sample([0.0, traj.duration])
    np.testing.assert_allclose(ends.q, [p.q_start, p.q_end], atol=1e-12)
    np.testing.assert_allclose(ends.qd, [p.qd_start, p.qd_end], atol=1e-12)


def test_the_polish_gives_the_same_result_with_a_pool():
    # its line searches go to the evaluator as batches: two workers evaluate them side by
    # side, and the search, which sees only the costs, takes the same steps
    from planner.evaluation import Evaluator
    from planner.parallel import open_executor

    p = load_problem("three-link")
    start = _coarse_start(p)
    polish = Collocation(polish=40, polish_warp=20, polish_bumps=2)
    serial, e_serial = polish._polish(p, Evaluator(p), start)
    with open_executor("local", 2, None, p) as executor:
        pooled, e_pooled = polish._polish(p, Evaluator(p, executor=executor), start)
    assert e_pooled.cost == e_serial.cost
    assert pooled.key() == serial.key()


def test_the_exact_friction_solve_prices_itself():
    """pricing_tol 0: every mesh solves once more with the exact friction
    (signs fixed from the smoothed solve); its NLP energy is the exact
    evaluator's within the quadrature's error (0.5 % on 24 intervals; 3 %
    on 12), and its motors keep the smoothed solve's directions."""
    from planner.collocation import motor_signs

    p = load_problem("three-link")
    r = Collocation(mesh=24, max_mesh=24, eps_schedule=(1.0,), pricing_tol=0.0).run(p)
    exact = [f for f in r.refinements if f["eps"] == 0.0]
    assert len(exact) == 1 and exact[0]["success"]
    assert exact[0]["pricing_error"] < 0.005
    smoothed = [f for f in r.refinements if f["eps"] == 1.0][0]
    assert smoothed["pricing_error"] > exact[0]["pricing_error"]
    signs = motor_signs(p.robot, r.trajectory, r.trajectory.duration, 24)
    assert signs.shape == (3, 72) and set(np.unique(signs)) <= {-1.0, 0.0, 1.0}


def test_single_link_min_energy_reaches_the_bang_coast_bang_bound():
    """B2 energy = the peak kinetic energy; with 30 N m and t_p = 1 s the
    optimum accelerates at the limit, coasts, brakes at the limit:
    v - v^2/30 = 1.57, E = v^2/2 = 1.381 J. A piecewise-constant acceleration
    on 16 intervals comes within a few per cent, never below."""
    p = load_problem("single-link-min-energy")
    v = (30.0 - math.sqrt(900.0 - 4 * 30 * 1.57 / 1.0 * 1.0)) / 2.0
    bound = 0.5 * v * v
    r = Collocation(mesh=16, max_mesh=16).run(p)
    assert r.best.admissible
    assert bound * (1 - 1e-6) <= r.best.result.energy_J <= bound * 1.03
    assert r.trajectory.duration == pytest.approx(1.0, abs=0.02)
    # the NLP's own figure is the evaluator's (the power is smooth in each interval)
    assert r.open_loop_energy_J == pytest.approx(r.best.result.energy_J, rel=0.02)


def test_single_link_min_time_is_bang_bang():
    """Minimum time under 30 N m: 2 sqrt(1.57 / 30) = 0.4575 s, representable
    exactly by a piecewise-constant acceleration on an even mesh."""
    p = load_problem("single-link-min-time")
    r = Collocation(mesh=8, max_mesh=8).run(p)
    assert r.best.admissible
    assert r.trajectory.duration == pytest.approx(2 * math.sqrt(1.57 / 30.0), rel=5e-3)


def test_three_link_coarse_mesh_beats_powell_and_agrees_with_the_evaluator():
    """12 intervals: well below Powell's 146 J (docs/planner.md) under the
    supply voltage and the step rule (joint speeds within the 0.6 rad/s the
    24 V supply drives), and the existing inverse-dynamics evaluator
    re-evaluates the trajectory close to the NLP's own figure (same model,
    exact friction sign)."""
    p = load_problem("three-link")
    r = Collocation(mesh=12, max_mesh=12, eps_schedule=(1.0, 0.3)).run(p)
    assert r.best.admissible and r.best.result.peak <= 5.0
    assert r.best.result.energy_J < 132.0
    qd = r.trajectory.sample(np.linspace(0.0, r.trajectory.duration, 2001)).qd
    assert np.abs(qd).max() <= 0.6
    assert r.open_loop_energy_J == pytest.approx(r.best.result.energy_J, rel=0.02)
    s = r.summary()
    assert s["solver"]["mesh_points"] == 13 and s["solver"]["iterations"] > 0
    assert [f["eps"] for f in s["refinements"]] == [1.0, 0.3]
    assert s["pricing_error"] == pytest.approx(
        abs(s["open_loop_energy_J"] - s["exact_open_loop_energy_J"])
        / s["exact_open_loop_energy_J"])


def test_solver_failure_keeps_the_best_admissible_trajectory(caplog):
    p = load_problem("three-link")
    r = Collocation(mesh=8, max_mesh=8, eps_schedule=(1.0,), max_iter=2).run(p)
    assert r.best.admissible
    assert r.best.cost <= r.initial.cost
    assert "IPOPT ended with" in r.stopped and "\n" not in r.stopped
    assert r.summary()["solver"]["status"] != "Solve_Succeeded"


def test_a_stalled_solve_is_solved_again_with_coarser_smoothing(monkeypatch):
    # the real solves, the one at eps 0.3 reported as IPOPT's iteration limit
    real = Collocation._solve

    def stalling(self, problem, N, eps, guess, rests=False, warm=True):
        raw, snapped, fig = real(self, problem, N, eps, guess, rests=rests, warm=warm)
        if eps == 0.3:
            fig = dict(fig, status="Maximum_Iterations_Exceeded", success=False)
        return raw, snapped, fig

    monkeypatch.setattr(Collocation, "_solve", stalling)
    p = load_problem("three-link")
    r = Collocation(mesh=12, max_mesh=12, eps_schedule=(1.0, 0.3)).run(p)
    s = r.summary()
    assert [(f["eps"], f["success"]) for f in s["refinements"]] == [
        (1.0, True), (0.3, False), (1.0, True)]
    assert s["solver"]["status"] == "Solve_Succeeded"
    assert "IPOPT ended with Maximum_Iterations_Exceeded on 12 intervals (eps 0.3)" in r.stopped
    assert r.best.admissible and r.best.result.energy_J < 132.0


def test_model_refuses_other_energy_measures():
    from planner.optimizer import MethodError
    from planner.problem import parse_problem

    text = load_problem("three-link").text.replace('model = "inverse"',
                                                   'model = "inverse"\nmeasure = "net"')
    with pytest.raises(MethodError, match="measure"):
        Collocation().run(parse_problem(text, "net.toml"))


def test_point_model_of_the_three_link_limits_torque():
    m = _Model(load_problem("three-link"), 0.1)
    assert m.n_pieces == 2 and not m.single


def test_cli_plan_collocation_json_setpoints_and_warm_start(tmp_path, capsys):
    from v15hil.cli import main

    out = tmp_path / "slme.sp"
    rc = main(["plan", "single-link-min-energy", "--method", "collocation", "--json",
               "--quiet", "--out", str(out)])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["method"] == "collocation" and d["admissible"]
    assert set(d["solver"]) == {"status", "iterations", "mesh_points", "solve_s"}
    assert d["open_loop_energy_J"] > 0 and d["refinements"]
    assert out.exists()
    rc = main(["plan", "single-link-min-energy", "--method", "collocation", "--json",
               "--quiet", "--warm-start", str(out)])
    assert rc == 0
    d2 = json.loads(capsys.readouterr().out)
    assert d2["energy_J"] <= d["energy_J"] * 1.01
    # the warm start's own energy is the run's start
    assert d2["initial_energy_J"] == pytest.approx(d["energy_J"], rel=0.02)


def test_cli_warm_start_errors(tmp_path, capsys):
    from v15hil.cli import main

    rc = main(["plan", "three-link", "--method", "powell", "--warm-start", "x.sp"])
    assert rc == 2
    assert "--warm-start" in capsys.readouterr().err
    rc = main(["plan", "three-link", "--method", "collocation", "--quiet",
               "--warm-start", str(tmp_path / "missing.sp")])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert "missing.sp" in err and len(err.splitlines()) == 1


def test_single_link_speed_limit_is_held():
    """With [limits].joint_speed = 1.6 rad/s (below the free optimum's 1.662)
    the optimum coasts at the limit: E = 1.6^2 / 2 = 1.28 J, and it arrives
    late, (1.57 + 1.6^2/30) / 1.6 = 1.0346 s."""
    from planner.problem import parse_problem

    text = load_problem("single-link-min-energy").text.replace(
        "[penalties]", "[limits]\njoint_speed = [1.6]\n\n[penalties]")
    p = parse_problem(text, "slme-speed.toml")
    r = Collocation(mesh=16, max_mesh=16).run(p)
    assert r.best.admissible
    qd = r.trajectory.sample(np.linspace(0, r.trajectory.duration, 2001)).qd
    assert np.abs(qd).max() <= 1.6
    assert r.best.result.energy_J == pytest.approx(1.28, rel=0.01)
    assert r.trajectory.duration == pytest.approx(1.0346, rel=0.02)
    # a faster trajectory is inadmissible for every method
    fast = load_problem("single-link-min-energy").initial_time_domain()
    ev = parse_problem(text.replace("initial = 1.0", "initial = 0.5"), "x.toml").evaluate(
        type(fast)(fast.spline, 0.5))
    assert not ev.admissible and "speed limit" in ev.reason


def test_v15_closed_loop_polish_starts_from_a_solve_whose_move_does_not_end():
    """On the pick and place the open-loop optimum brakes late: in the
    closed loop its move does not end within the window (inadmissible), and
    the polish takes it from there to an admissible trajectory far below the
    initial one, whose move ends."""
    p = load_problem("v15-pick-place")
    try:
        r = Collocation(mesh=16, max_mesh=16, eps_schedule=(1.0,), polish=120,
                        polish_warp=60).run(p)
    finally:
        p.close()
    assert not any(f["admissible"] for f in r.refinements)      # every solve lags the loop
    assert r.best.admissible and r.trajectory is not r.initial_trajectory
    assert r.best.cost < 0.5 * r.initial.cost
    assert r.best.result.figures["move_end"]["ended"]
