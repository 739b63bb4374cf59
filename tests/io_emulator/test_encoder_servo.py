"""Encoder counters (16-bit, 4000 counts per motor revolution, wrap both ways)
and servo drivers (12-bit D/A, K_DAC volts per count into the velocity servo),
checked against the plant's own motor angles and the servo's steady state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil_interface import addresses as A
from io_emulator.hardware import HardwareEmulator
from hil_interface.registers import signed
from robot_model.parameters import load_robot, robot_section

from .conftest import powered, run_powered

IO = robot_section("v15", "io")
CPR = IO["encoder_counts_per_rev"]


def extend(readings):
    """The software's extended count (io.md): add wrapped differences."""
    total, out = 0, [0]
    for a, b in zip(readings, readings[1:]):
        d = b - a
        if d > 32767:
            d -= 65536
        elif d < -32768:
            d += 65536
        total += d
        out.append(total)
    return out


def test_counter_follows_the_motor_angle(hw):
    powered(hw)
    hw.write(A.SERVO_DRIVER[0], 16, 300)
    hw.write(A.SERVO_DRIVER[1], 16, -150)
    angles, counts = [], []
    for _ in range(30):
        angles.append(hw.plant.outputs().motor_angle.copy())
        counts.append([hw.read(A.ENCODER[k], 16) for k in range(3)])
        run_powered(hw, 10)
    angles = np.array(angles)
    for k in range(3):
        ext = np.array(extend([c[k] for c in counts]))
        expected = (angles[:, k] - angles[0, k]) * CPR / (2 * math.pi)
        assert np.all(np.abs(ext - expected) <= 1.0), k
    assert abs(angles[-1, 0] - angles[0, 0]) > 1.0  # the motor really turned


@pytest.mark.parametrize("preload,count", [(0xFFF0, 300), (0x0010, -300)])
def test_rollover_in_both_directions(hw, preload, count):
    powered(hw)
    hw.write(A.ENCODER[0], 16, preload)
    m0 = hw.plant.outputs().motor_angle[0]
    assert hw.read(A.ENCODER[0], 16) == preload
    hw.write(A.SERVO_DRIVER[0], 16, count)
    readings = [preload]
    wrapped = False
    for _ in range(20):
        run_powered(hw, 10)
        r = hw.read(A.ENCODER[0], 16)
        wrapped |= (r < preload) if count > 0 else (r > preload)
        readings.append(r)
    assert wrapped
    moved = (hw.plant.outputs().motor_angle[0] - m0) * CPR / (2 * math.pi)
    assert abs(extend(readings)[-1] - moved) <= 1.0
    assert abs(moved) > 0x20  # it passed the wrap


def test_power_up_counts_come_from_the_seed():
    with HardwareEmulator(seed=5) as a, HardwareEmulator(seed=5) as b, \
            HardwareEmulator(seed=6) as c:
        ra = [a.read(x, 16) for x in A.ENCODER]
        assert ra == [b.read(x, 16) for x in A.ENCODER]
        assert ra != [c.read(x, 16) for x in A.ENCODER]


def test_wrist_counters_and_drivers_keep_what_is_written(hw):
    hw.write(A.ENCODER[4], 16, 1234)
    hw.write(A.SERVO_DRIVER[5], 16, -77)
    powered(hw)
    run_powered(hw, 50)
    assert hw.read(A.ENCODER[4], 16) == 1234
    assert signed(hw.read(A.SERVO_DRIVER[5], 16)) == -77


def steady_motor_speed(counts: int, k: int = 0) -> float:
    """Velocity servo in steady state on a vertical axis (no gravity load):
    K_m K_SF K_P (v - K_tach w) = tau_mu + K_f w  (plant.md), v = K_DAC counts."""
    r = load_robot("v15")
    g = r.drives.K_m[k] * r.amplifier.K_SF * r.amplifier.K_P
    v = IO["K_DAC"] * counts
    tau_mu, K_f = r.friction.tau_mu[k], r.friction.K_f[k]
    return (g * v - math.copysign(tau_mu, v)) / (g * r.amplifier.K_tach + K_f)


@pytest.mark.parametrize("counts", [200, -400])
def test_servo_driver_sets_the_amplifier_input_voltage(hw, counts):
    powered(hw)
    hw.write(A.SERVO_DRIVER[0], 16, counts)
    run_powered(hw, 300)  # settle (mechanical time constant of a few ms)
    c0 = hw.read(A.ENCODER[0], 16)
    run_powered(hw, 100)
    c1 = hw.read(A.ENCODER[0], 16)
    measured = extend([c0, c1])[1] / CPR * 2 * math.pi / 0.1
    assert measured == pytest.approx(steady_motor_speed(counts), rel=0.01)


def test_the_da_saturates_at_its_12_bit_range(hw):
    card = hw.cards[0]
    hw.write(A.SERVO_DRIVER[0], 16, 3000)
    hw.write(A.SERVO_DRIVER[1], 16, -3000)
    hw.write(A.SERVO_DRIVER[2], 16, 1000)
    assert card.driver_voltages() == pytest.approx(
        [2047 * IO["K_DAC"], -2048 * IO["K_DAC"], 1000 * IO["K_DAC"]])
    assert signed(hw.read(A.SERVO_DRIVER[0], 16)) == 3000  # readback is what was written


def test_unpowered_drivers_do_not_move_the_arm(hw):
    hw.write(A.SERVO_DRIVER[0], 16, 500)  # no watchdog, no relays
    c0 = hw.read(A.ENCODER[0], 16)
    hw.advance(200)
    assert hw.read(A.ENCODER[0], 16) == c0
