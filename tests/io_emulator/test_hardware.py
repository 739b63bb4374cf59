"""The emulator's stepping: advancing over a long interval is the plant of a
1 kHz loop; runs are deterministic; its parameters are checked."""

from __future__ import annotations

import numpy as np
import pytest

from hil_interface import addresses as A
from io_emulator.hardware import HardwareEmulator
from io_emulator.io_parameters import load_io
from robot_model.parameters import ParameterError
from v15base.errors import UserError


def scripted(hw, step):
    """The same register writes at the same virtual times, advancing by ``step``."""
    hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
    hw.write(A.SERVO_ENABLE_CARD0, 8, 1)
    plan = {0: (300, -200, 100), 40: (-150, 80, 0), 70: (0, 0, 0)}
    states = []
    while hw.time_ms < 120:
        if hw.time_ms in plan:
            for k, c in enumerate(plan[hw.time_ms]):
                hw.write(A.SERVO_DRIVER[k], 16, c)
        if hw.time_ms % 10 == 0 and hw.time_ms < 90:  # stop reloading: trips at 100 ms
            hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
        hw.advance(step)
        if hw.time_ms % 10 == 0:
            o = hw.plant.outputs()
            states.append((hw.time_ms, o.motor_angle.copy(), o.motor_speed.copy(),
                           [hw.read(a, 16) for a in A.ENCODER[:3]], hw.servo_powered))
    return states


def test_long_intervals_are_bit_identical_to_1khz_steps():
    with HardwareEmulator() as a, HardwareEmulator() as b:
        fine, coarse = scripted(a, 1), scripted(b, 10)
    assert len(fine) == len(coarse) == 12
    for f, c in zip(fine, coarse):
        assert f[0] == c[0]
        assert np.array_equal(f[1], c[1]) and np.array_equal(f[2], c[2])
        assert f[3] == c[3] and f[4] == c[4]
    assert fine[-1][4] is False  # the watchdog tripped inside an interval


def test_runs_are_deterministic_with_noise():
    faults = [{"kind": "adc_noise", "channel": 3, "sigma_V": 0.5}]

    def run():
        with HardwareEmulator(seed=21, faults=faults) as hw:
            hw.read(A.AD_START, 16)
            out = []
            for _ in range(20):
                hw.advance(1)
                hw.write(A.RTI600_BASE, 16, 3)
                out.append(hw.read(A.RTI600_BASE, 16))
                out += [hw.read(a, 16) for a in A.FORCE_DATA_WORDS]
            return out

    assert run() == run()


def test_plant_rate_sets_the_clock():
    with HardwareEmulator(plant_rate_hz=500) as hw:
        assert hw.step_ms == 2
        with pytest.raises(UserError, match="multiple of the plant step"):
            hw.advance(3)
        hw.write(A.WATCHDOG_CARD0, 8, 0x40)  # 5.02 ms -> 6 ms at 2 ms steps
        hw.write(A.SERVO_ENABLE_CARD0, 8, 1)
        hw.advance(4)
        assert hw.servo_powered
        hw.advance(2)
        assert not hw.servo_powered
    for bad in (0, 300, 1.5, True):
        with pytest.raises(UserError, match="plant_rate_hz"):
            HardwareEmulator(plant_rate_hz=bad)


def test_advance_refuses_bad_durations(hw):
    for bad in (-1, 1.5, "10", None):
        with pytest.raises(UserError):
            hw.advance(bad)
    assert hw.time_ms == 0
    hw.advance(0)
    assert hw.time_ms == 0


def test_robot_without_io_table_is_refused():
    with pytest.raises(ParameterError, match="robots.three-link.io: missing"):
        HardwareEmulator("three-link")
    with pytest.raises(UserError, match="three-joint"):
        HardwareEmulator("single-link")


def test_mismatch_robot_inherits_the_io_table():
    assert load_io("v15-mismatch").K_DAC == load_io("v15").K_DAC
    with HardwareEmulator("v15-mismatch") as hw:
        assert hw.read(A.STATUS_CARD0, 8) == A.STATUS_WATCHDOG


def test_a_given_plant_is_used_and_left_open():
    from plant_fmu.plant import Plant

    with Plant() as plant:
        with HardwareEmulator(plant=plant) as hw:
            assert hw.plant is plant
            hw.advance(5)
        plant.step(0.001)  # still usable
        assert plant.time == pytest.approx(0.006)


def test_closed_emulator_refuses_to_advance():
    hw = HardwareEmulator()
    hw.close()
    hw.close()
    with pytest.raises(UserError, match="closed"):
        hw.advance(1)


def test_tool_force_and_hand_controller_are_checked(hw):
    with pytest.raises(UserError):
        hw.set_tool_force([1.0, 2.0])
    with pytest.raises(UserError):
        hw.set_tool_force([1.0, float("nan"), 0.0])
    with pytest.raises(UserError):
        hw.set_hand_controller([0.0])


def test_tool_force_acts_on_the_plant(hw):
    q0 = hw.plant.outputs().q.copy()
    hw.set_tool_force([200.0, 0.0, 0.0])
    hw.advance(200)  # servo off: joint 1 is free, 2 and 3 braked
    q = hw.plant.outputs().q
    assert abs(q[0] - q0[0]) > 1e-3
    assert q[1:] == pytest.approx(q0[1:], abs=1e-9)
