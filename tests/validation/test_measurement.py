"""The energy measurement from the RTI-600's 12-bit channels: known power
gives the known energy within the quantisation bound, against the plant's
own truth and against plant.md's friction physics; the plausibility checks
flag a faulty channel and nothing else."""

from __future__ import annotations

import numpy as np
import pytest

from io_emulator.rti600 import code as adc_code
from planner.validation.execute import execute
from planner.validation.measurement import (MotorSamples, Scaling, measure, sample_weights,
                                            sampled_energy, supply_power)

from .conftest import PERIOD, Q_START, ROBOT, cosine_move

S = Scaling.for_robot("v15")
IO_LSB = 20.0 / 4096


def codes_for(current_A, speed_rad_s):
    """What the card converts: the emulator's own converter (truncating)."""
    cur = [adc_code(i / S.A_per_V) for i in current_A]
    tach = [adc_code(w * S.V_per_rad_s) for w in speed_rad_s]
    return cur, tach


def test_half_step_errors_follow_from_the_scalings():
    # 20 V / 4096 / 2 = 2.44 mV: 9.77 mA of current (4 A/V), and
    # 2.44 mV / (10 V per 1000 rpm * 0.25 = 0.02387 V s/rad) = 0.102 rad/s
    assert S.delta_i == pytest.approx(IO_LSB / 2 * 4.0)
    assert S.delta_omega == pytest.approx(IO_LSB / 2 / (10.0 / 1000 * 60 / (2 * np.pi) * 0.25))


def test_constant_power_gives_its_energy_within_the_bound():
    # joint 1: 2 A at 100 rad/s for 1 s: 0.29 * 2 * 100 + 2^2 * 3 = 70 W -> 70 J;
    # joint 2: 3 A against -50 rad/s: v_a i = 3^2 * 3 - 0.29 * 3 * 50 = -16.5 W, the
    # drive returns power, which its supply cannot store: 0 J (the seed's formula
    # charges the copper loss anyway: 27 J);
    # joint 3: at rest, no current: 0 J
    n = 100
    cur, tach = codes_for([2.0, 3.0, 0.0], [100.0, -50.0, 0.0])
    s = MotorSamples(np.arange(n) * 10, [cur] * n, [tach] * n)
    m = measure(s)
    expected = [70.0, 0.0, 0.0]
    for j in range(3):
        assert abs(m.per_joint_J[j] - expected[j]) <= m.quantisation_bound_per_joint_J[j]
    assert m.seed_formula_J == pytest.approx(70.0 + 27.0, abs=m.quantisation_bound_J)
    assert m.quantisation_bound_per_joint_J[0] < 0.02 * 70.0       # 12 bits are fine here
    assert m.samples == n and m.sample_period_ms == 10.0
    assert m.peak_current_A[0] == pytest.approx(2.0, abs=S.delta_i)
    assert not m.overcurrent


def test_each_sample_stands_for_its_share_of_the_window():
    s = MotorSamples([0, 10, 20, 30], [[2048] * 3] * 4, [[2048] * 3] * 4)
    assert sample_weights(s.t_ms).tolist() == pytest.approx([0.01] * 4)
    # samples half-way between the D/A writes at 5, 15, 25: each covers one period
    assert sample_weights(s.t_ms, 5, 25).tolist() == pytest.approx([0.0, 0.01, 0.01, 0.0])
    # every millisecond of the window is counted exactly once, whatever the sample grid
    for period in (1, 3, 7, 10, 20):
        t = np.arange(0, 2000, period)
        assert sample_weights(t, 105, 1495).sum() == pytest.approx(1.39)
    p = supply_power([[1.0, -1.0, 0.0]], [[10.0, 10.0, 0.0]], S.K_m, S.R)
    assert p[0].tolist() == pytest.approx([0.29 * 10 + 3.0, 3.0 - 0.29 * 10, 0.0])


def test_overcurrent_is_reaching_the_amplifier_limit():
    cur, tach = codes_for([18.2, 0.0, 0.0], [0.0, 0.0, 0.0])
    m = measure(MotorSamples([0, 10], [cur] * 2, [tach] * 2))
    assert m.overcurrent and m.peak_current_A[0] == pytest.approx(18.2, abs=2 * S.delta_i)


@pytest.fixture(scope="module")
def constant_speed(tmp_path_factory):
    """Joint 1 accelerates in 0.5 s to 0.2 rad/s and turns at that speed;
    joints 2 and 3 hold (in-process engine, the RTI-600 sampled every cycle)."""
    from controller.setpoint_file import write_setpoints

    v, ta, T = 0.2, 0.5, 3.0
    t = np.arange(int(round(T / PERIOD)) + 1) * PERIOD
    pos = np.where(t < ta, v * (t / 2 - ta / (2 * np.pi) * np.sin(np.pi * t / ta)),
                   v * ta / 2 + v * (t - ta))
    q = np.tile(Q_START, (len(t), 1))
    q[:, 0] += pos
    path = tmp_path_factory.mktemp("known") / "joint1.sp"
    write_setpoints(path, t, q, header={"robot": "v15", "period_s": PERIOD})
    return execute(path, engine="inprocess", record=path.with_suffix(".mcap")), v


def test_measured_energy_equals_the_plants_own_within_quantisation(constant_speed):
    """The same formula on the FMU's exact current and motor speed at the
    same instants: the 12-bit measurement is within its derived bound."""
    ex, _ = constant_speed
    d = ex.data
    m = measure(d.samples, d.cycles, t_from_ms=ex.t_from_ms, t_to_ms=ex.t_to_ms)
    w = sample_weights(d.samples.t_ms, ex.t_from_ms, ex.t_to_ms)
    at = np.isin(d.plant["t_ms"], d.samples.t_ms[w > 0])
    assert at.sum() == m.samples                     # one plant sample per A/D sample
    truth = sampled_energy(d.plant["current"][at], d.plant["motor_speed"][at], w[w > 0],
                           S.K_m, S.R)
    for j in range(3):
        assert abs(m.per_joint_J[j] - truth[j]) <= m.quantisation_bound_per_joint_J[j]
    assert m.energy_J > 100.0                         # joint 2 holds the arm: real energy


def test_constant_speed_power_is_friction_physics(constant_speed):
    """plant.md: at constant speed with joints 2, 3 still, joint 1's motor
    torque is its friction tau_mu + K_f omega (no load: its inertia does not
    change), i = tau / K_m, p = tau omega + i^2 (R_a + R_Tr)."""
    ex, v = constant_speed
    a, b = 1500, 3000                                 # after the PI has caught up
    m = measure(ex.data.samples, ex.data.cycles, t_from_ms=a, t_to_ms=b)
    w = v / abs(ROBOT.drives.motor_to_joint[0][0])    # 20 rad/s at the motor
    tau = ROBOT.friction.tau_mu[0] + ROBOT.friction.K_f[0] * w
    i = tau / ROBOT.drives.K_m[0]
    p = tau * w + i * i * (ROBOT.drives.R_a[0] + ROBOT.drives.R_Tr[0])
    expected = p * (b - a) / 1000.0                   # 16.1 J
    # quantisation, plus 1 % for the servo counts dithering by one around the speed
    assert abs(m.per_joint_J[0] - expected) <= m.quantisation_bound_per_joint_J[0] + 0.01 * expected
    # the current of a sliding motor: samples half a period after a write see
    # the velocity servo's transient of a count's dither, their median does not
    s = ex.data.samples.window(a, b)
    assert float(np.median(S.current(s.current_code)[:, 0])) == pytest.approx(i, abs=0.05)


def test_healthy_run_has_all_channels_plausible(constant_speed):
    ex, _ = constant_speed
    m = measure(ex.data.samples, ex.data.cycles)
    assert [c.channel for c in m.channels] == [0, 1, 2, 3, 4, 5]
    assert all(c.plausible for c in m.channels), [c.reason for c in m.channels]
    assert all(c.checked > 0 for c in m.channels)


@pytest.mark.parametrize("fault, channel", [
    ({"kind": "adc_offset", "channel": 1, "offset_V": 0.25}, 1),      # 1 A on joint 2
    ({"kind": "adc_stuck", "channel": 0, "value_V": 0.0}, 0),         # joint 1 reads 0 A
    ({"kind": "adc_offset", "channel": 3, "offset_V": 0.05}, 3),      # 2.1 rad/s on joint 1
    ({"kind": "adc_stuck", "channel": 1, "value_V": 9.9}, 1),         # 39.6 A: impossible
])
def test_a_faulty_channel_is_flagged_and_only_it(setpoint_file, tmp_path, fault, channel):
    t, q = cosine_move([0.3, -0.2, 0.0], 1.0, 0.3)
    path = setpoint_file(t, q)
    ex = execute(path, engine="inprocess", record=tmp_path / "f.mcap",
                 faults=[{**fault, "start_ms": 200}])
    m = measure(ex.data.samples, ex.data.cycles)
    bad = [c.channel for c in m.implausible]
    if channel == 3:
        # the current check of joint 1 relies on its tachometer: not checked
        assert bad == [3]
        assert "not checked" in m.channels[0].reason
    else:
        assert bad == [channel], [c.reason for c in m.channels]
    flagged = m.channels[[c.channel for c in m.channels].index(channel)]
    assert 200 <= flagged.first_bad_ms <= 400
    assert flagged.reason
