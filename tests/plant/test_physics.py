"""The plant against physics: an independent dynamics library (pinocchio), the
energy balance, a hand calculation of the holding current, brakes, stiction."""

import ctypes
import dataclasses
import math

import numpy as np
import pytest

from robot_model.parameters import load_robot
from robot_model.pinocchio_model import PinocchioArm
from plant_fmu.plant import Plant
from plant_fmu.variables import parameter_values, real_variables

START = (0.7853, -0.7853, -0.524)


def _c_terms(raw_fmu):
    """The FMU binary's own rigid-body routine, called through ctypes."""
    raw = raw_fmu()
    lib = raw.fmu.dll
    fn = lib.v15_rigid_body_terms
    P = ctypes.POINTER(ctypes.c_double)
    fn.argtypes = [P, P, P, P, P, P]
    fn.restype = ctypes.c_int
    return fn


def _params_vector(robot):
    values = parameter_values(load_robot("v15")) | parameter_values(robot)
    reals = real_variables()
    return np.array([values.get(v.name, v.start or 0.0) for v in reals], dtype=float)


def _arr(x):
    return np.ascontiguousarray(x, dtype=float).ctypes.data_as(ctypes.POINTER(ctypes.c_double))


@pytest.mark.parametrize("robot_name", ["v15", "v15-mismatch", "three-link"])
def test_c_dynamics_agree_with_pinocchio_on_random_states(raw_fmu, robot_name):
    """Mass matrix, gravity, and Coriolis/centrifugal terms (the bias with
    gravity switched off, so that no cancellation hides them), 120 states."""
    fn = _c_terms(raw_fmu)
    robot = load_robot(robot_name)
    no_gravity = dataclasses.replace(robot, gravity=np.zeros(3))
    params, params_ng = _params_vector(robot), _params_vector(no_gravity)
    arm, arm_ng = PinocchioArm(robot), PinocchioArm(no_gravity)
    rng = np.random.default_rng(1995)

    def rel(a, b):
        return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)

    for _ in range(120):
        q = rng.uniform(-math.pi, math.pi, 3)
        qd = rng.uniform(-2.0, 2.0, 3)
        M, h, g = np.zeros(9), np.zeros(3), np.zeros(3)
        assert fn(_arr(params), _arr(q), _arr(qd), _arr(M), _arr(h), _arr(g)) == 0
        assert rel(M.reshape(3, 3), arm.mass_matrix(q)) < 1e-9
        assert rel(h, arm.bias(q, qd)) < 1e-9
        if robot.gravity.any():
            assert rel(g, arm.gravity(q)) < 1e-9
        coriolis = np.zeros(3)
        assert fn(_arr(params_ng), _arr(q), _arr(qd), _arr(M), _arr(coriolis), _arr(g)) == 0
        assert rel(coriolis, arm_ng.bias(q, qd)) < 1e-9


def test_motor_side_acceleration_matches_pinocchio(raw_fmu):
    """ME derivatives (free motion, no friction, servo off, no brakes) equal
    (J_a + T^T M T)^-1 (-T^T h) from pinocchio."""
    raw = raw_fmu("ModelExchange")
    vr = raw.vr
    q0 = np.array([0.3, -1.0, 0.7])
    qd0 = np.array([0.4, -0.3, 0.5])
    start = {f"q_start[{k+1}]": q0[k] for k in range(3)}
    start |= {f"qd_start[{k+1}]": qd0[k] for k in range(3)}
    start |= {f"tau_mu[{k}]": 0.0 for k in (1, 2, 3)}
    start |= {f"K_f[{k}]": 0.0 for k in (1, 2, 3)}
    start |= {f"braked_joint[{k}]": False for k in (1, 2, 3)}
    raw.init(**start)
    buf = (ctypes.c_double * 13)()
    raw.fmu.getDerivatives(buf, 13)
    dx = np.array(buf)
    robot = load_robot("v15")
    arm = PinocchioArm(robot)
    T = robot.drives.motor_to_joint
    omega_dot = np.linalg.solve(arm.motor_mass_matrix(q0), -T.T @ arm.bias(q0, qd0))
    np.testing.assert_allclose(dx[3:6], omega_dot, rtol=1e-9, atol=1e-9)
    assert raw.fmu.getReal([vr["tip_position[1]"], vr["tip_position[2]"], vr["tip_position[3]"]]) \
        == pytest.approx(arm.tip_position(q0).tolist(), abs=1e-12)


def test_energy_balance_over_a_powered_motion():
    """Supplied (signed) = dissipated + change of kinetic + potential energy."""
    with Plant() as plant:
        o0 = plant.outputs()
        rng = np.random.default_rng(7)
        plant.set_inputs(servo_enable=True)
        for k in range(300):  # 3 s of varied commands, 100 Hz zero-order hold
            v = (2.5 * math.sin(k / 30), 0.8 * math.sin(k / 23) + 0.1, -0.8 * math.cos(k / 19))
            plant.set_inputs(servo_voltage=np.asarray(v) + rng.normal(0, 0.02, 3))
            plant.step(0.01)
        o = plant.outputs()
        d_mech = (o.kinetic_energy - o0.kinetic_energy) + (o.potential_energy - o0.potential_energy)
        assert o.energy_net > 50.0  # a real motion, hundreds of joules
        residual = o.energy_net - (o.energy_dissipated + d_mech)
        assert abs(residual) < 1e-3 * o.energy_net, residual
        # the positive-part energy is at least the net energy
        assert o.energy_total >= o.energy_net - 1e-9
        assert o.energy_total == pytest.approx(float(np.sum(o.energy)))


def test_energy_balance_holds_with_friction_free_free_swing():
    """Servo off, no brakes, no friction: mechanical energy is conserved."""
    overrides = {f"braked_joint[{k}]": False for k in (1, 2, 3)}
    overrides |= {f"tau_mu[{k}]": 0.0 for k in (1, 2, 3)} | {f"K_f[{k}]": 0.0 for k in (1, 2, 3)}
    with Plant(q_start=(0.0, -0.3, 0.4), qd_start=(0.5, 0.0, 0.0), overrides=overrides) as plant:
        o0 = plant.outputs()
        e0 = o0.kinetic_energy + o0.potential_energy
        plant.step(1.0)
        o = plant.outputs()
        assert abs(o.q[1] - o0.q[1]) > 0.05  # it really swung
        e = o.kinetic_energy + o.potential_energy
        assert abs(e - e0) < 1e-6 * max(1.0, abs(o.kinetic_energy))
        assert o.energy_net == 0.0 and o.energy_dissipated == 0.0


def _hold(plant, q_ref, seconds, kp=200.0, ki=2000.0, dt=0.001):
    """A test-side PI on the amplifier input (not the controller under test)."""
    integ = np.zeros(3)
    T = plant.robot.drives.motor_to_joint
    sign = np.sign(np.diag(T))
    for _ in range(int(round(seconds / dt))):
        e = np.asarray(q_ref) - plant.outputs().q
        integ += e * dt
        plant.set_inputs(servo_voltage=sign * (kp * e + ki * integ))
        plant.step(dt)


def test_shoulder_holding_current_matches_hand_calculation():
    """Friction off so the shoulder's current carries the whole gravity load.

    By hand, in the vertical plane of link 2 (theta2 = -45 deg up, link 3 at
    -45 deg + 30 deg, i.e. 15 deg above horizontal): joint-2 gravity torque
    = g (m2 * 0.37 cos 45 + m3 (0.6 cos 45 - 0.0314 cos 15)); joint 3's own
    torque g m3 (-0.0314 cos 15) reaches motor 2 through the coupling term.
    Motor 2 load = n2 * tau2 + n32 * tau3 (T^T tau), current = load / K_m.
    """
    robot = load_robot("v15")
    g, m2, m3 = 9.81, robot.links.mass[1], robot.links.mass[2]
    c45, c15 = math.cos(math.radians(45.0)), math.cos(math.radians(15.0))
    # the posture is 0.7853 / 0.524 rad, not exactly 45 / 30 degrees: use those
    c45 = math.cos(0.7853)
    c15 = math.cos(0.7853 - 0.524)
    tau2 = g * (m2 * 0.37 * c45 + m3 * (0.6 * c45 - 0.0314 * c15))
    tau3 = g * m3 * (-0.0314 * c15)
    T = robot.drives.motor_to_joint
    # the sign of the joint torque that holds the arm up: gravity pulls theta2
    # towards 0 (down), so the holding torque is negative in theta2
    load_motor2 = T[1, 1] * (-tau2) + T[2, 1] * (-tau3)
    i_hand = load_motor2 / robot.drives.K_m[1]
    assert abs(i_hand) == pytest.approx(6.9, abs=0.2)  # about 7 A at this posture

    overrides = {f"tau_mu[{k}]": 0.0 for k in (1, 2, 3)} | {f"K_f[{k}]": 0.0 for k in (1, 2, 3)}
    with Plant(q_start=START, overrides=overrides) as plant:
        plant.set_inputs(servo_enable=True)
        _hold(plant, START, 2.0)
        o = plant.outputs()
        np.testing.assert_allclose(o.q, START, atol=2e-4)
        assert np.max(np.abs(o.qd)) < 1e-4
        assert o.current[1] == pytest.approx(i_hand, rel=2e-3)


def test_brakes_hold_joints_2_and_3_with_servo_power_off():
    with Plant(q_start=START) as plant:
        plant.set_inputs(servo_enable=True, servo_voltage=(0.5, 0.5, 0.5))
        plant.step(0.2)  # moving
        o_moving = plant.outputs()
        assert np.max(np.abs(o_moving.qd[1:])) > 1e-3
        plant.set_inputs(servo_enable=False)
        plant.step(0.001)
        o_off = plant.outputs()
        assert o_off.brake_engaged
        assert np.all(o_off.current == 0.0)
        plant.step(3.0)
        o_end = plant.outputs()
        assert np.max(np.abs(o_end.q[1:] - o_off.q[1:])) < 1e-9  # held
        assert np.all(o_end.qd[1:] == 0.0)
        assert o_end.energy_total == o_off.energy_total  # no current, no energy


def test_joint_1_coasts_against_friction_with_servo_off():
    with Plant(q_start=START, qd_start=(0.3, 0.0, 0.0)) as plant:
        plant.step(0.05)
        o1 = plant.outputs()
        assert o1.qd[0] > 0.0 and o1.q[0] > START[0]
        plant.step(3.0)
        o2 = plant.outputs()
        assert o2.qd[0] == 0.0  # stopped by friction, then held by stiction
        q_stop = o2.q[0]
        plant.step(2.0)
        assert plant.outputs().q[0] == q_stop  # no creep


def test_stiction_holds_a_joint_under_a_sub_threshold_torque_without_creeping():
    """Joint 1 (vertical axis, no gravity): a servo voltage whose torque is
    below tau_mu leaves it exactly at rest; above it, it moves."""
    robot = load_robot("v15")
    amp, drives = robot.amplifier, robot.drives
    tau_per_volt = drives.K_m[0] * amp.K_SF * amp.K_P
    v_break = robot.friction.tau_mu[0] / tau_per_volt
    with Plant(q_start=START) as plant:
        plant.set_inputs(servo_enable=True, servo_voltage=(0.9 * v_break, 0.0, 0.0))
        plant.step(0.0)
        q0 = plant.outputs().q[0]
        plant.step(5.0)
        o = plant.outputs()
        assert o.q[0] == q0 and o.qd[0] == 0.0
        plant.set_inputs(servo_voltage=(1.2 * v_break, 0.0, 0.0))
        plant.step(0.5)
        assert plant.outputs().q[0] > q0 + 1e-5


def test_current_saturation_and_overcurrent_latch():
    with Plant(q_start=START) as plant:
        plant.set_inputs(servo_enable=True, servo_voltage=(0.0, 0.0, 0.0))
        plant.step(0.1)
        assert not plant.outputs().overcurrent
        plant.set_inputs(servo_voltage=(10.0, 0.0, 0.0))  # full-scale speed step
        plant.step(0.01)
        o = plant.outputs()
        assert o.overcurrent
        assert np.max(np.abs(o.current)) <= load_robot("v15").drives.i_max + 1e-12
        plant.set_inputs(servo_voltage=(0.0, 0.0, 0.0))
        plant.step(2.0)
        assert plant.outputs().overcurrent  # latched


def test_default_step_is_accurate_against_a_ten_times_finer_step():
    def run(step):
        with Plant(q_start=START, overrides={"step_size": step}) as plant:
            plant.set_inputs(servo_enable=True)
            for k in range(200):
                plant.set_inputs(servo_voltage=(2 * math.sin(k / 20), 0.3 * math.sin(k / 15),
                                                -0.3 * math.sin(k / 11)))
                plant.step(0.01)
            return plant.outputs()

    coarse, fine = run(1e-3), run(1e-4)
    assert np.max(np.abs(coarse.q - fine.q)) < 1e-4
    assert coarse.energy_total == pytest.approx(fine.energy_total, rel=5e-3)


def test_external_force_acts_through_the_jacobian_transpose():
    """A vertical force at the tool point changes the shoulder's holding
    current by J^T F (mapped to motor 2) / K_m."""
    robot = load_robot("v15")
    arm = PinocchioArm(robot)
    overrides = {f"tau_mu[{k}]": 0.0 for k in (1, 2, 3)} | {f"K_f[{k}]": 0.0 for k in (1, 2, 3)}
    currents = []
    for fz in (0.0, -100.0):
        with Plant(q_start=START, overrides=overrides) as plant:
            plant.set_inputs(servo_enable=True, force_ext=(0.0, 0.0, fz))
            _hold(plant, START, 2.0)
            currents.append(plant.outputs().current.copy())
    tau = arm.tip_jacobian(START).T @ np.array([0.0, 0.0, -100.0])
    expected = -(robot.drives.motor_to_joint.T @ tau) / robot.drives.K_m
    np.testing.assert_allclose(currents[1] - currents[0], expected, rtol=5e-3, atol=5e-3)


def test_surface_pushes_only_while_penetrated_and_never_pulls():
    robot = load_robot("v15")
    arm = PinocchioArm(robot)
    z_tip = arm.tip_position(START)[2]
    k = 1.0e5
    # the surface 2 mm above the tool point: pushed up by k * 2 mm at the start
    overrides = {"surface_enabled": True, "surface_height": z_tip + 0.002,
                 "surface_stiffness": k, "surface_damping": 0.0}
    with Plant(q_start=START, overrides=overrides) as plant:
        o = plant.outputs()
        assert o.tip_position[2] == pytest.approx(z_tip, abs=1e-12)
        np.testing.assert_allclose(plant_force(plant), [0.0, 0.0, k * 0.002], atol=1e-6)
        # raise the shoulder (motor 2 positive turns joint 2 negative: up): no force
        plant.set_inputs(servo_enable=True, servo_voltage=(0.0, 3.0, 0.0))
        plant.step(0.3)
        o2 = plant.outputs()
        assert o2.tip_position[2] > z_tip + 0.002
        assert plant_force(plant)[2] == 0.0


def plant_force(plant):
    """contact_force read through the FMU (an output beyond PlantOutputs)."""
    return np.array(plant.read(["contact_force[1]", "contact_force[2]", "contact_force[3]"]))


def test_hanging_mass_weighs_until_released_exactly_at_its_time():
    overrides = {"hanging_mass": 2.55, "hanging_release_time": 0.0505}
    with Plant(q_start=START, overrides=overrides) as plant:
        read = lambda: np.array(plant.read(["tool_force[1]", "tool_force[2]", "tool_force[3]"]))
        np.testing.assert_allclose(read(), [0.0, 0.0, -2.55 * 9.81], atol=1e-12)
        plant.step(0.050)
        np.testing.assert_allclose(read(), [0.0, 0.0, -2.55 * 9.81], atol=1e-12)
        plant.step(0.001)
        np.testing.assert_allclose(read(), [0.0, 0.0, 0.0], atol=1e-12)


def test_energy_balance_with_contact_and_external_force():
    """net supply + work of tool forces = dissipated + change of mechanical energy."""
    arm = PinocchioArm("v15")
    z_tip = arm.tip_position(START)[2]
    overrides = {"surface_enabled": True, "surface_height": z_tip - 0.05,
                 "pad_thickness": 0.01, "surface_damping": 800.0}
    with Plant(q_start=START, overrides=overrides) as plant:
        o0 = plant.outputs()
        plant.set_inputs(servo_enable=True, force_ext=(5.0, -3.0, 0.0))
        for k in range(150):  # lower the tool onto the padded surface, then lift
            plant.set_inputs(servo_voltage=(0.2 * math.sin(k / 10), 0.6 if k < 100 else -0.6, 0.0))
            plant.step(0.01)
        o = plant.outputs()
        ext = plant.read(["energy_external"])[0]
        assert abs(ext) > 0.1
        d_mech = (o.kinetic_energy - o0.kinetic_energy) + (o.potential_energy - o0.potential_energy)
        residual = o.energy_net + ext - (o.energy_dissipated + d_mech)
        assert abs(residual) < 2e-3 * o.energy_net, residual
