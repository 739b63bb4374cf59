"""The impedance law as a ControllerLaw, without the emulator: it hands its
joint setpoints to the one PI law, turns the sensed force into base axes,
starts bumpless and takes new parameters at run time."""

import numpy as np
import pinocchio as pin
import pytest

from controller.force_sensor import ForceArea
from controller.impedance.law import ImpedanceLaw
from controller.impedance.parameters import ImpedanceParameters, parameters_with
from controller.law import make_law
from controller.law_protocol import ControllerLaw, HoldState
from controller.pi_law import PiLaw
from v15base.errors import UserError
from .conftest import PERIOD, model_step

Q0 = np.array([0.7853, -0.7853, -1.0])


def tool_rotation(law, q):
    pin.framesForwardKinematics(law.arm.model, law.arm.data, np.asarray(q, float))
    return law.arm.data.oMf[law.arm.tool].rotation.copy()


def test_is_a_controller_law_made_by_name():
    law = make_law("impedance", "v15")
    assert isinstance(law, ControllerLaw) and law.name == "impedance"
    assert law.period == PERIOD
    with pytest.raises(UserError, match="ImpedanceParameters"):
        law.validate({"b": 10})


def test_without_force_it_outputs_what_the_pi_law_would():
    """The model rests at the command, the joint setpoint is the command's
    posture again: the same counts as PI on the same setpoint."""
    law, pi = ImpedanceLaw("v15", force=ForceArea()), PiLaw.for_robot("v15")
    setpoint = Q0 + [0.002, -0.003, 0.004]
    hold = HoldState(q=setpoint, servo_counts=[3, -7, 5])
    law.reset(hold)
    pi.reset(hold)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = Q0 + rng.normal(scale=1e-3, size=3)
        np.testing.assert_array_equal(law.update(setpoint, q), pi.update(setpoint, q))


def test_first_output_after_a_switch_equals_the_counts_being_output():
    law = ImpedanceLaw("v15", force=ForceArea())
    law.reset(HoldState(q=Q0, servo_counts=[12, -40, 33]))
    assert law.update(Q0, Q0).tolist() == [12, -40, 33]


def test_sensed_force_is_turned_into_base_axes():
    area = ForceArea()
    law = ImpedanceLaw("v15", force=area)
    law.reset(HoldState(q=Q0))
    f_base = np.array([3.0, -4.0, 25.0])
    area.put(0, np.concatenate([tool_rotation(law, Q0).T @ f_base, np.zeros(3)]))
    law.update(Q0, Q0)
    np.testing.assert_allclose(law.last.force, f_base, atol=1e-12)
    assert law.last.fresh_force
    law.update(Q0, Q0)                       # no new sample: the last one again, counted
    assert not law.last.fresh_force and law.stale_force == 1


def test_desired_position_follows_the_model_under_a_force_step():
    m, b, k, F = 20.0, 20.0, 200.0, 25.0
    area = ForceArea()
    law = ImpedanceLaw("v15", parameters_with(ImpedanceParameters(), {"m": m, "b": b, "k": k}),
                       force=area)
    law.reset(HoldState(q=Q0))
    x0 = law.arm.tip_position(Q0)
    R = tool_rotation(law, Q0)
    area.put(0, np.concatenate([R.T @ [0.0, 0.0, F], np.zeros(3)]))
    z = []
    for _ in range(300):
        law.update(Q0, Q0)                   # the arm held where it is
        z.append(law.last.x_desired[2] - x0[2])
        assert law.last.ik_residual < 1e-6
        np.testing.assert_allclose(law.arm.tip_position(law.last.q_desired), law.last.x_desired,
                                   atol=1e-6)
    t = PERIOD * np.arange(1, 301)
    np.testing.assert_allclose(z, model_step(t, m, b, k, F), atol=1e-9)


def test_parameters_change_at_run_time_without_a_jump():
    area = ForceArea()
    law = ImpedanceLaw("v15", parameters_with(ImpedanceParameters(), {"b": 20}), force=area)
    law.reset(HoldState(q=Q0))
    area.put(0, np.concatenate([tool_rotation(law, Q0).T @ [0.0, 0.0, 25.0], np.zeros(3)]))
    for _ in range(40):
        law.update(Q0, Q0)
    before, v = law.last.x_desired.copy(), law.last.v_desired.copy()
    bad = parameters_with(ImpedanceParameters(), {"b": 20})
    bad.k = -1.0
    with pytest.raises(UserError, match="impedance k"):
        law.set_parameters(bad)
    assert law.parameters.b.tolist() == [20.0] * 3
    law.set_parameters(parameters_with(ImpedanceParameters(), {"b": 600, "K_P": 4000}))
    law.update(Q0, Q0)
    assert law.model.b.tolist() == [600.0] * 3 and law.pi.gains.K_P.tolist() == [4000.0] * 3
    # the model carries on from where it was: one period at its velocity, at most
    step = np.abs(law.last.x_desired - before)
    assert 0.0 < step[2] <= abs(v[2]) * PERIOD + 25.0 / 20.0 * PERIOD ** 2
    assert step[:2].max() < 1e-12


def test_switch_opens_and_closes_the_force_device():
    calls = []

    class Device:
        def open(self):
            calls.append("open")

        def close(self):
            calls.append("close")

    law = ImpedanceLaw("v15", device=Device())
    law.open()
    law.close()
    assert calls == ["open", "close"]
    with pytest.raises(UserError, match="latest"):
        law.connect_force(object())


@pytest.mark.parametrize("command_velocity, lag", [("zero", 130.0 * 0.05 / 200.0),
                                                   ("difference", 0.0)])
def test_moving_command_lag(command_velocity, lag):
    """A command ramp at v = 0.05 m/s: with the cart at rest the damper
    drags the mass behind by b v / k; with the cart moving at the commanded
    velocity there is no lag."""
    p = ImpedanceParameters(command_velocity=command_velocity)
    law = ImpedanceLaw("v15", p, force=ForceArea())
    law.reset(HoldState(q=Q0))
    x0 = law.arm.tip_position(Q0)
    q_c = Q0
    for i in range(1, 601):
        q_c = law.ik.solve(x0 + [0.0, 0.0, -0.05 * PERIOD * i], q_c)
        law.update(q_c, Q0)
    s = law.last
    # the command is held over each period (half a period late on average)
    # and x_desired is the model one period after x_command's instant
    assert s.x_desired[2] - s.x_command[2] == pytest.approx(lag - 0.05 * PERIOD / 2, abs=1e-6)
