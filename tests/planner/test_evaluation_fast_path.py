"""The compiled closed loop (station/direct_loop.py) against the Python
loop of station.direct_loop.direct_closed_loop, the reference: the same run to
the last bit, on the V15 move and where the PI law clips and holds its
integral, and the same planner energies."""

import functools

import numpy as np
import pytest

import planner.energy_closed_loop as ecl
from station import direct_loop
from controller.pi_law import PiGains, PiLaw
from station.direct_loop import direct_closed_loop
from planner.energy_closed_loop import ClosedLoopModel
from planner.problem import load_problem
from planner.splines import c2_cubic
from planner.trajectory import TimeDomainTrajectory
from robot_model.parameters import load_robot
from plant_fmu.plant import Plant
from v15base.errors import UserError

pytestmark = pytest.mark.skipif(not direct_loop.available(),
                                reason="no C compiler for the compiled loop")

FIELDS = ("t", "q_measured", "q_true", "servo_counts", "current", "energy_total", "overcurrent")
Q_START = np.asarray(load_robot("v15").postures["pick_place_start"], dtype=float)


@pytest.fixture(scope="module")
def model():
    m = ClosedLoopModel("v15")
    yield m
    m.close()


def both(rows, model_or_plant, law, **kwargs):
    """(reference, compiled) runs from the same start, with the law's and
    the plant's state after each."""
    out = []
    for compiled in (False, True):
        plant = model_or_plant
        plant.reset(q_start=rows[0])
        law.reset()
        run = direct_closed_loop(rows, plant, law, compiled=compiled, **kwargs)
        out.append((run, law.integral.copy(), law.last_output.copy(), plant.time,
                    plant.outputs()))
    return out


def assert_same(ref, fast):
    (a, ia, la, ta, oa), (b, ib, lb, tb, ob) = ref, fast
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    np.testing.assert_array_equal(ia, ib)
    np.testing.assert_array_equal(la, lb)
    assert ta == tb
    for f in ("q", "qd", "motor_angle", "current", "energy"):
        np.testing.assert_array_equal(getattr(oa, f), getattr(ob, f), err_msg=f)
    assert oa.energy_total == ob.energy_total


def test_v15_move_is_the_same_run_to_the_last_bit(model):
    problem = load_problem("v15-pick-place")
    traj = problem.initial_time_domain()
    rows = model.cycle_setpoints(traj)
    ref, fast = both(rows, model.plant, model.law)
    assert_same(ref, fast)
    assert fast[0].energy_total[-1] > 1000.0          # the run does real work
    problem.close()


def test_v15_planner_energy_is_identical(monkeypatch):
    problem = load_problem("v15-pick-place")
    traj = problem.initial_time_domain()
    fast = problem.evaluate(traj)
    monkeypatch.setattr(ecl, "direct_closed_loop",
                        functools.partial(direct_closed_loop, compiled=False))
    ref = problem.evaluate(traj)
    problem.close()
    assert fast.cost == ref.cost
    a, b = fast.result, ref.result
    assert a.energy_J == b.energy_J and a.energy_J > 1000.0
    assert (a.admissible, a.peak) == (b.admissible, b.peak)
    assert a.figures == b.figures


def test_clipping_and_anti_windup_agree(model):
    # 0.5 rad in 0.1 s: the outputs clip at +-1000 and the integral is held
    traj = TimeDomainTrajectory(c2_cubic([0, 1], [Q_START, Q_START + [-0.5, 0.3, 0.2]]), 0.1)
    rows = np.vstack([model.cycle_setpoints(traj)] + [traj.sample([0.1]).q] * 60)
    ref, fast = both(rows, model.plant, model.law)
    assert np.any(np.abs(ref[0].servo_counts) == 1000)
    assert_same(ref, fast)


@pytest.mark.parametrize("integral", ["sum", "time"])
def test_other_gains_and_exact_angles_agree(integral):
    law = PiLaw.for_robot("v15", PiGains(K_P=[3000.0, 6000.0, 4000.0], K_I=[50.0, 150.0, 80.0],
                                         limit=800, integral=integral))
    rows = np.tile(Q_START, (300, 1))
    rows[:, 0] += np.linspace(0.0, 0.4, 300)
    rows[:, 1] -= 0.2 * np.sin(np.linspace(0.0, np.pi, 300))
    with Plant(q_start=Q_START) as plant:
        for quantize in (True, False):
            assert_same(*both(rows, plant, law, quantize=quantize, q_known=Q_START))


def test_a_run_continued_from_a_running_state_agrees():
    # servos already on, integral non-zero, the plant past t = 0
    rows = np.tile(Q_START, (150, 1)) + [0.05, -0.05, 0.02]
    states = []
    for compiled in (False, True):
        law = PiLaw.for_robot("v15")
        with Plant(q_start=Q_START) as plant:
            direct_closed_loop(rows[:50], plant, law, compiled=False)
            run = direct_closed_loop(rows[50:], plant, law, compiled=compiled, q_known=Q_START)
            states.append((run, law.integral.copy(), law.last_output.copy(), plant.time,
                           plant.outputs()))
    assert_same(*states)


def test_other_laws_take_the_python_loop():
    class Hold(PiLaw):
        pass

    law = Hold.for_robot("v15")
    assert not direct_loop.supports(law)
    rows = np.tile(Q_START, (5, 1))
    with Plant(q_start=Q_START) as plant:
        assert direct_closed_loop(rows, plant, law).servo_counts.shape == (5, 3)
        with pytest.raises(UserError, match="PI law on a Plant only"):
            direct_closed_loop(rows, plant, law, compiled=True)


def test_ties_round_half_to_even_as_python_does():
    # exact binary fractions: K_P e = 2.5 and 12.5 counts in the first cycle
    q0 = np.array([0.5, -0.75, -0.5])
    law = PiLaw.for_robot("v15", PiGains(K_P=[40.0, 40.0, 40.0], K_I=[0.0, 0.0, 0.0]))
    rows = np.tile(q0 + [0.0625, 0.3125, 0.0], (3, 1))
    with Plant(q_start=q0) as plant:
        ref, fast = both(rows, plant, law, q_known=q0)
    assert ref[0].servo_counts[0].tolist() == [2, -12, 0]
    assert_same(ref, fast)
