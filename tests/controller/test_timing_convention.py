"""The cycle timing convention: the planner's direct closed loop (PI law +
bare Plant) and the in-process runner (controller talking to the emulated
cards through registers) give the same run; transports do not change it."""

import numpy as np
import pytest

from controller import signals as S
from controller.pi_law import PiLaw
from station.direct_loop import direct_closed_loop
from plant_fmu.plant import Plant
from .conftest import Q_START
from v15base.errors import UserError


def pick_place_like(n=400):
    """Joint 1 swings 1.5 rad with a cosine profile while joint 2 lifts and lowers."""
    s = np.clip(np.arange(n) / (n - 50), 0, 1)
    sp = np.tile(Q_START, (n, 1))
    sp[:, 0] += -1.5 * (0.5 - 0.5 * np.cos(np.pi * s))
    sp[:, 1] += -0.4 * np.sin(np.pi * s)
    return sp


def test_direct_closed_loop_equals_lockstep(runner):
    sp = pick_place_like()
    rec = runner(homing="skip").run(sp)
    with Plant(q_start=Q_START) as plant:
        d = direct_closed_loop(sp, plant, PiLaw.for_robot("v15"), period_ms=10, q_known=Q_START)
    np.testing.assert_array_equal(d.servo_counts, rec.servo_counts)
    np.testing.assert_array_equal(d.q_measured, rec.q_measured)
    np.testing.assert_array_equal(d.q_true, rec.q_true)
    assert d.energy_total[-1] - d.energy_total[0] == pytest.approx(rec.energy, rel=1e-12)
    assert rec.energy > 100.0          # the run does real work


def test_unquantised_direct_loop_is_within_planner_tolerance(runner):
    """Measuring exact plant angles instead of encoder counts moves the
    energy by far less than the planner's 0.5 % agreement budget."""
    sp = pick_place_like()
    rec = runner(homing="skip").run(sp)
    with Plant(q_start=Q_START) as plant:
        d = direct_closed_loop(sp, plant, PiLaw.for_robot("v15"), quantize=False)
    assert d.energy_total[-1] - d.energy_total[0] == pytest.approx(rec.energy, rel=0.005)


def test_virtual_can_transport_gives_the_same_run(runner):
    sp = S.sinewave(Q_START, [0.1, 0.05, 0.05], [0.5, 0.3, 0.2], [0.0, 0.0, 0.0], n=150)
    a = runner(transport="inprocess").run(sp)
    b = runner(transport="virtual-can").run(sp)
    for k, v in a.arrays().items():
        np.testing.assert_array_equal(v, b.arrays()[k], err_msg=k)


def test_runs_are_deterministic(runner):
    sp = pick_place_like(150)
    a, b = runner(seed=3).run(sp), runner(seed=3).run(sp)
    for k, v in a.arrays().items():
        np.testing.assert_array_equal(v, b.arrays()[k], err_msg=k)


@pytest.mark.parametrize("bad, word", [
    (np.zeros((10, 2)), "shape"),
    ([[0.1, np.nan, 0.0]], "some joints NaN"),
    ([[0.1, np.inf, 0.0]], "infinite"),
    ("abc", "numeric"),
])
def test_malformed_setpoint_arrays_are_refused(runner, bad, word):
    run = runner()
    with pytest.raises(UserError, match=word):
        run.run(bad)
    assert run.time_ms == 0 and run.cycle.cycles == 0
