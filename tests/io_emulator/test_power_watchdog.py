"""Servo enable relays, status register bits 0 and 3, the watchdog count-down
and what cutting servo power does to the plant (brakes on joints 2 and 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil_interface import addresses as A
from robot_model.parameters import robot_section

from .conftest import powered, run_powered

FULL_MS = robot_section("v15", "io")["watchdog_full_scale_ms"]


def test_power_up_state(hw):
    assert hw.read(A.STATUS_CARD0, 8) == A.STATUS_WATCHDOG  # count-down at zero
    assert hw.read(A.STATUS_CARD1, 8) == A.STATUS_WATCHDOG
    assert not hw.servo_powered
    hw.write(A.SERVO_ENABLE_CARD0, 8, 1)
    assert not hw.servo_powered  # relays closed, but the watchdog has not been reloaded
    hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
    assert hw.servo_powered and hw.read(A.STATUS_CARD0, 8) == 0


def test_relays_switch_power_and_brakes(hw):
    powered(hw)
    run_powered(hw, 20)
    assert not hw.plant.outputs().brake_engaged
    hw.write(A.SERVO_ENABLE_CARD0, 8, 0)
    assert not hw.servo_powered
    q0 = hw.plant.outputs().q.copy()
    run_powered(hw, 500)
    out = hw.plant.outputs()
    assert out.brake_engaged
    assert np.all(out.current == 0.0)
    # joints 2 and 3 are held against gravity; nothing drives joint 1
    assert out.q[1:] == pytest.approx(q0[1:], abs=1e-9)


def test_watchdog_0xff_trips_after_about_20_ms(hw):
    powered(hw)
    hw.advance(19)
    assert hw.read(A.STATUS_CARD0, 8) == 0 and hw.servo_powered
    hw.advance(1)
    assert hw.read(A.STATUS_CARD0, 8) == A.STATUS_WATCHDOG
    assert not hw.servo_powered
    assert hw.time_ms == round(FULL_MS)


@pytest.mark.parametrize("value", [0x00, 0x01, 0x0D, 0x40, 0x80, 0xC0, 0xFE])
def test_watchdog_trip_time_scales_with_the_value(hw, value):
    expected = max(1, math.ceil(value * FULL_MS / 255))  # v * 20/255 ms, whole plant steps
    powered(hw)
    hw.write(A.WATCHDOG_CARD0, 8, value)
    hw.advance(expected - 1)
    assert hw.servo_powered, f"tripped before {expected} ms"
    hw.advance(1)
    assert not hw.servo_powered and hw.read(A.STATUS_CARD0, 8) & A.STATUS_WATCHDOG


def test_trip_inside_a_long_interval_cuts_the_plant_at_the_trip_time(hw):
    """advance(100) over a trip at 20 ms gives the plant of a 1 kHz loop that
    cut power at 20 ms."""
    from io_emulator.hardware import HardwareEmulator

    powered(hw)
    hw.write(A.SERVO_DRIVER[0], 16, 500)
    hw.advance(100)
    with HardwareEmulator(seed=1) as ref:
        powered(ref)
        ref.write(A.SERVO_DRIVER[0], 16, 500)
        for t in range(100):
            ref.advance(1)
            if ref.time_ms == 20:
                assert not ref.servo_powered
    assert np.array_equal(hw.plant.outputs().motor_angle, ref.plant.outputs().motor_angle)
    assert np.array_equal(hw.plant.outputs().motor_speed, ref.plant.outputs().motor_speed)


def test_a_trip_opens_the_relays_until_the_software_closes_them(hw):
    powered(hw)
    hw.advance(25)
    assert not hw.servo_powered
    hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
    assert hw.read(A.STATUS_CARD0, 8) == 0
    assert not hw.servo_powered  # relays were opened by the trip
    hw.write(A.SERVO_ENABLE_CARD0, 8, 1)
    assert hw.servo_powered


def test_periodic_reload_keeps_power(hw):
    powered(hw)
    run_powered(hw, 1000, period=10)
    assert hw.servo_powered
    run_powered(hw, 200, period=19)
    assert hw.servo_powered


def test_card1_watchdog_does_not_cut_the_modelled_joints(hw):
    powered(hw)
    hw.write(A.WATCHDOG_CARD1, 8, 0x01)
    hw.write(A.SERVO_ENABLE_CARD1, 8, 1)
    run_powered(hw, 50)
    assert hw.read(A.STATUS_CARD1, 8) == A.STATUS_WATCHDOG
    assert hw.servo_powered and not hw.cards[1].powered


def test_relay_byte_uses_bit_0(hw):
    hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
    hw.write(A.SERVO_ENABLE_CARD0, 8, 0xFE)
    assert not hw.servo_powered
    hw.write(A.SERVO_ENABLE_CARD0, 8, 0x01)
    assert hw.servo_powered
