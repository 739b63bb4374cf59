"""Closed-loop energy: PI law + plant FMU, against inverse dynamics and the
in-process runner."""

import importlib.util

import numpy as np
import pytest

from planner.energy_closed_loop import ClosedLoopModel
from planner.energy_inverse import InverseDynamicsModel
from planner.problem import load_problem
from planner.splines import c2_cubic
from planner.trajectory import TimeDomainTrajectory


@pytest.fixture(scope="module")
def model():
    m = ClosedLoopModel("v15")
    yield m
    m.close()


def move(q0, q1, T):
    return TimeDomainTrajectory(c2_cubic([0, 1], [q0, q1]), T)


@pytest.fixture(scope="module")
def motion_only():
    """The model without a settling allowance: the motion's own time."""
    m = ClosedLoopModel("v15", settle_s=0.0)
    yield m
    m.close()


def test_agrees_with_inverse_dynamics_for_a_slow_well_tracked_motion(motion_only):
    # every joint slides all the way (friction then has one value in both
    # models), 20 s for a 1 rad move: tracking error stays small
    traj = move([0.0, -1.2, -0.3], [1.0, -1.0, -0.6], 20.0)
    closed = motion_only.evaluate(traj)
    inverse = InverseDynamicsModel("v15", samples=2001).evaluate(traj)
    assert closed.admissible and inverse.admissible
    assert closed.figures["max_tracking_error_rad"] < 5e-3
    assert closed.energy_J == pytest.approx(inverse.energy_J, rel=0.01)


def test_reset_between_evaluations_reproduces_the_energy(model):
    a = move([0.7853, -0.7853, -0.524], [0.2, -1.0, -0.5], 5.0)
    b = move([0.0, -1.2, -0.3], [1.0, -1.0, -0.6], 3.0)
    first = model.evaluate(a).energy_J
    model.evaluate(b)
    assert model.evaluate(a).energy_J == first


def test_reaching_the_current_limit_is_inadmissible(model):
    r = model.evaluate(move([0.7853, -0.7853, -0.524], [0.2853, -0.7853, -0.524], 0.1))
    assert not r.admissible
    assert r.peak == pytest.approx(18.2) and "18.2 A" in r.reason
    assert r.figures["peak_current_A"] == r.peak and "joint 1 peaks at 18.2 A" in r.reason


def test_the_peak_counts_every_integration_step(model):
    # the FMU's own peak of the armature current (current_peak), not the cycles' samples
    # alone: the reason and the report's peak are one figure
    r = model.evaluate(move([0.7853, -0.7853, -0.524], [0.2, -1.0, -0.5], 5.0))
    o = model.plant.outputs()
    assert r.figures["peak_current_A"] == pytest.approx(float(o.current_peak.max()))
    assert r.figures["peak_current_A"] >= r.figures["peak_current_sampled_A"]


def test_run_covers_the_motion_time_and_the_settling_allowance(model, motion_only):
    traj = move([0.7853, -0.7853, -0.524], [0.6, -0.8, -0.5], 1.0)
    rows = motion_only.cycle_setpoints(traj)
    assert rows.shape == (100, 3)                 # cycles at t_0 .. t_99, plant runs to 1 s
    np.testing.assert_allclose(rows[0], traj.sample([0.0]).q[0])
    np.testing.assert_allclose(rows[-1], traj.sample([0.99]).q[0])
    # the robot's allowance (1 s on the V15): the final setpoint held 100 cycles more
    assert model.settle_s == 1.0
    full = model.cycle_setpoints(traj)
    assert full.shape == (200, 3)
    np.testing.assert_array_equal(full[:100], rows)
    np.testing.assert_allclose(full[100:], np.tile(traj.sample([1.0]).q[0], (100, 1)))
    r = model.evaluate(traj)
    assert r.figures["window_s"] == pytest.approx(2.0)
    # the energy counts the whole window: more than the motion alone (joint 2 holds)
    assert r.energy_J > motion_only.evaluate(traj).energy_J + 100.0


@pytest.mark.skipif(importlib.util.find_spec("station.in_process") is None,
                    reason="station/in_process.py (the in-process runner) is absent")
def test_agrees_with_the_full_lockstep_runner_on_the_v15_move(model):
    from station.in_process import InProcessRunner

    problem = load_problem("v15-pick-place")
    traj = problem.initial_time_domain()
    fast = model.evaluate(traj)
    rows = model.cycle_setpoints(traj)
    direct = model.run_setpoints(rows)
    with InProcessRunner("v15", q_start=rows[0], homing="skip") as runner:
        rec = runner.run(rows)
    assert rec.energy == pytest.approx(fast.energy_J, rel=0.005)
    np.testing.assert_allclose(rec.q_true, direct.q_true, atol=1e-6)
    np.testing.assert_array_equal(rec.servo_counts, direct.servo_counts)
