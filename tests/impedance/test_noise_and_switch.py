"""Sensor noise through the model (a second-order low-pass), and switching
between PI and impedance through the switch controller without a jump."""

import numpy as np
import pytest
from scipy import linalg, signal

from experiments.impedance.environment import EnvironmentPlant
from experiments.impedance.force_loop import ForceLoop
from controller.impedance.law import ImpedanceLaw
from station.in_process import InProcessRunner
from controller.pi_law import PiGains, PiLaw
from .conftest import IO, PERIOD

Q0 = np.array([0.7853, -0.7853, -1.0])


def stationary_std(m, b, k, sigma):
    """Std of the model's position for a white force sequence of std sigma
    held over each period (discrete Lyapunov equation of the ZOH model)."""
    A = np.array([[0.0, 1.0], [-k / m, -b / m]])
    B = np.array([[0.0], [1.0 / m]])
    Ad, Bd, *_ = signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), PERIOD, "zoh")
    return float(np.sqrt(linalg.solve_discrete_lyapunov(Ad, Bd @ Bd.T * sigma ** 2)[0, 0]))


def test_noise_is_smoothed(scenario):
    """+-0.5 N (robots.toml: sigma 0.25 N) on the sensor, no force otherwise.
    Passed through statically (x = x_c + F / k) it would move the tool by
    sigma / k; the model's low-pass leaves sqrt(dt k / 2b) of that."""
    m, b, k = 20.0, 130.0, 200.0
    r = scenario("step-force", step_N=0.0, b=b, duration_s=18.0)
    w = r.t >= 2.0
    sigma = float(np.std(r.force_z[w]))
    # what the chain senses: the board's noise (and its quantisation)
    assert sigma == pytest.approx(IO.force_noise_N, rel=0.10)
    ripple_model = float(np.std(r.z_desired[w]))
    ripple_arm = float(np.std(r.z[w]))
    # 16 s of a ~0.4 s correlation time: ~20 independent samples, a standard
    # error of ~16 % on the std; 35 % is about two of them
    assert ripple_model == pytest.approx(stationary_std(m, b, k, sigma), rel=0.35)
    assert ripple_model < 0.15 * sigma / k
    assert ripple_arm < 0.2 * sigma / k
    assert np.abs(r.servo_counts[w]).max() < 30


def run_switches(hanging_mass=0.0):
    plant = EnvironmentPlant("v15", Q0, {"hanging_mass": hanging_mass,
                                         "hanging_release_time": 1e6})
    runner = InProcessRunner(q_start=Q0, plant=plant, homing="skip")
    try:
        loop = ForceLoop(runner.client)
        loop.open()
        law = ImpedanceLaw("v15", force=loop.area)
        pi = PiLaw.for_robot("v15", PiGains(period=PERIOD))

        def on_cycle(r, k):
            loop.tick(r.time_ms)
            if k == 150:
                r.cycle.request_switch(law)
            if k == 300:
                r.cycle.request_switch(pi)

        rec = runner.run(None, duration_s=4.5, on_cycle=on_cycle)
    finally:
        runner.close()
        plant.close()
    names = [m.text for m in rec.messages if "switched" in m.text]
    return rec, law, names


def jump_around(rec, k, half=5):
    d = np.abs(np.diff(rec.servo_counts[k - half:k + half], axis=0)).max()
    dq = np.abs(np.diff(rec.q_measured[k - half:k + half], axis=0)).max()
    return d, dq


def test_switching_pi_impedance_pi_does_not_jump():
    rec, law, names = run_switches()
    assert names == ["controller switched to impedance", "controller switched to pi"]
    assert law.cycles > 100
    steady, _ = jump_around(rec, 100, half=40)          # PI holding: cycle-to-cycle change
    for k in (150, 300):
        d, dq = jump_around(rec, k + 2)
        assert d <= steady + 1
        assert dq < 1e-4                               # rad: no step in the posture
    assert np.abs(rec.q_measured[-1] - Q0).max() < 5e-4


def test_switching_into_impedance_under_load_yields_smoothly():
    """A 25 N weight hangs from the tool (sensor unbiased): after the switch
    the arm gives way along the model, starting from rest."""
    rec, law, _ = run_switches(hanging_mass=25.0 / 9.81)
    k = 152                                             # the switch completes here
    d, _ = jump_around(rec, k, half=3)
    steady, _ = jump_around(rec, 100, half=40)
    assert d <= steady + 2
    from robot_model.pinocchio_model import PinocchioArm

    arm = PinocchioArm("v15")
    z = np.array([arm.tip_position(q)[2] for q in rec.q_measured])
    dz = np.diff(z[k:k + 20])
    assert np.all(np.abs(dz[:3]) < 1e-4)                # starts from rest ...
    assert z[k + 100] < z[k] - 0.02                      # ... and gives way downwards


def test_parameters_change_at_run_time_through_the_cycle():
    """Change-controller-parameters task: b = 20 -> 400 half a second after
    the weight is released (mid-swing); the swing stops, a bad value is
    refused mid-run."""
    from dataclasses import replace

    from controller.impedance.parameters import ImpedanceParameters, parameters_with
    from v15base.errors import UserError

    plant = EnvironmentPlant("v15", Q0, {"hanging_mass": 25.0 / 9.81, "hanging_release_time": 1.0})
    p20 = parameters_with(ImpedanceParameters(), {"b": 20})
    law = ImpedanceLaw("v15", p20)
    runner = InProcessRunner(q_start=Q0, plant=plant, homing="skip", law=law)
    refused = []
    try:
        loop = ForceLoop(runner.client)
        loop.open()
        law.connect_force(loop.area)
        runner.stall(10)
        x0 = law.arm.tip_position(Q0)
        q_c = law.ik.solve(x0 + [0.0, 0.0, 25.0 / 200.0], Q0)
        v_before, zd = [], []

        def on_cycle(r, k):
            loop.tick(r.time_ms)
            if k > 0:
                zd.append(law.last.x_desired[2] - x0[2])
            if r.time_ms == 1500:
                v_before.append(abs(law.last.v_desired[2]))
                try:
                    r.cycle.request_parameters(replace(p20, k=-1.0))
                except UserError as exc:
                    refused.append(str(exc))
                r.cycle.request_parameters(parameters_with(p20, {"b": 400}))

        rec = runner.run(lambda t: q_c, duration_s=4.0, on_cycle=on_cycle)
    finally:
        runner.close()
        plant.close()
    assert refused and "impedance k" in refused[0]
    assert law.parameters.b.tolist() == [400.0] * 3
    assert v_before[0] > 0.1                          # swinging at 0.1 m/s and more
    # the model, overdamped from then on, creeps to F / k without crossing it
    zd = np.array(zd[150:])
    assert np.all(zd < 0.125) and np.all(np.diff(zd) > -1e-5)     # (-1e-5: sensor noise)
    # the arm: the swing is gone (with b = 20 it would still swing by +-6 cm)
    z = np.array([law.arm.tip_position(q)[2] for q in rec.q_measured]) - x0[2]
    assert np.abs(z[rec.t >= 2.5] - 0.125).max() < 0.005
    assert np.abs(np.diff(rec.servo_counts[145:155], axis=0)).max() < 60
