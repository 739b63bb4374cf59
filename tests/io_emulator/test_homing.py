"""Home status / home latch enable: the side bits flip as a joint passes its
home edge, the latch bits drop on the reference pulse (once per motor
revolution); the io.md homing procedure finds the home posture."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil_interface import addresses as A
from io_emulator.hardware import HardwareEmulator
from hil_interface.registers import BusError, BusErrorCode
from robot_model.parameters import load_robot, robot_section

from .conftest import powered

IO = robot_section("v15", "io")
T = np.asarray(load_robot("v15").drives.motor_to_joint)
START = load_robot("v15").postures["pick_place_start"]
HOME_Q = np.asarray(IO["home_q"])
# the geometry of robots.toml, computed here on its own
EDGE = HOME_Q + np.asarray(IO["home_edge_offset_rev"]) * 2 * math.pi * np.abs(np.diag(T))
HOME_MOTOR = np.linalg.solve(T, HOME_Q)


def pulse_index(motor_angle, k):
    return math.floor((motor_angle - HOME_MOTOR[k]) / (2 * math.pi))


def side_bit(status, k):
    return status >> (4 + k) & 1


def latch_bit(status, k):
    return status >> k & 1


@pytest.mark.parametrize("joint,q_joint,counts", [(1, 0.05, -25), (2, 0.05, 60), (2, 0.01, -40)])
def test_bits_follow_edge_and_reference_pulse(joint, q_joint, counts):
    k = joint - 1
    q_start = np.array(START, dtype=float)
    q_start[k] = q_joint
    with HardwareEmulator(q_start=q_start, seed=3) as hw:
        powered(hw)
        hw.write(A.HOME_LATCH_CARD0, 8, 0xF0 | (1 << k))
        hw.write(A.SERVO_DRIVER[k], 16, counts)
        m0 = hw.plant.outputs().motor_angle[k]
        saw_side = set()
        latched_at = None
        for _ in range(1500):
            if hw.time_ms % 10 == 0:
                hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
            hw.advance(1)
            out = hw.plant.outputs()
            status = hw.read(A.HOME_STATUS_CARD0, 8)
            assert side_bit(status, k) == int(out.q[k] < EDGE[k]), hw.time_ms
            saw_side.add(side_bit(status, k))
            crossed = pulse_index(out.motor_angle[k], k) != pulse_index(m0, k)
            if latched_at is None:
                assert latch_bit(status, k) == int(not crossed), hw.time_ms
                if crossed:
                    latched_at = hw.time_ms
            else:
                assert latch_bit(status, k) == 0  # stays low once latched
            for other in range(4):
                if other != k:
                    assert latch_bit(status, other) == 1
        assert latched_at is not None, "the joint never passed a reference pulse"
        assert saw_side == {0, 1}, "the joint never passed its home edge"


def test_upper_bits_must_be_kept_high(hw):
    hw.write(A.HOME_LATCH_CARD0, 8, 0xF1)
    with pytest.raises(BusError) as info:
        hw.write(A.HOME_LATCH_CARD0, 8, 0x03)
    assert info.value.code == BusErrorCode.VALUE
    assert hw.cards[0].home.enable == 0x1  # unchanged


def test_clearing_the_enable_releases_the_latch():
    q_start = np.array(START, dtype=float)
    q_start[0] = 0.002  # just above joint 1's home pulse
    with HardwareEmulator(q_start=q_start) as hw:
        powered(hw)
        hw.write(A.HOME_LATCH_CARD0, 8, 0xF1)
        hw.write(A.SERVO_DRIVER[0], 16, -30)
        for _ in range(20):
            hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
            hw.advance(10)
        assert latch_bit(hw.read(A.HOME_STATUS_CARD0, 8), 0) == 0
        hw.write(A.HOME_LATCH_CARD0, 8, 0xF0)
        assert hw.read(A.HOME_STATUS_CARD0, 8) & 0x0F == 0x0F


def test_card1_home_status_reads_unmodelled_joints(hw):
    hw.write(A.HOME_LATCH_CARD1, 8, 0xF3)
    hw.advance(10)
    assert hw.read(A.HOME_STATUS_CARD1, 8) == 0x0F


def test_coarse_advance_catches_the_pulse_like_1khz():
    """With a latch armed the emulator steps at the plant rate, so one
    advance(200) latches exactly as 200 advance(1) do."""
    q_start = np.array(START, dtype=float)
    q_start[0] = 0.0004  # the pulse is passed before the single reload expires
    runs = []
    for step in (1, 200):
        with HardwareEmulator(q_start=q_start) as hw:
            powered(hw)
            hw.write(A.WATCHDOG_CARD0, 8, 0x00)
            hw.write(A.SERVO_DRIVER[0], 16, -30)
            hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
            hw.write(A.HOME_LATCH_CARD0, 8, 0xF1)
            for _ in range(200 // step):
                hw.advance(step)
            runs.append((hw.read(A.HOME_STATUS_CARD0, 8), hw.plant.outputs().motor_angle.copy()))
    assert runs[0][0] == runs[1][0]
    assert latch_bit(runs[0][0], 0) == 0
    assert np.array_equal(runs[0][1], runs[1][1])


def creep(hw, k, counts, until, limit_ms=20000):
    hw.write(A.SERVO_DRIVER[k], 16, counts)
    while not until(hw.read(A.HOME_STATUS_CARD0, 8)):
        hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
        hw.advance(1)
        assert hw.time_ms < limit_ms, "homing did not finish"
    hw.write(A.SERVO_DRIVER[k], 16, 0)


def test_homing_procedure_of_io_md_finds_home():
    q_start = np.array(START, dtype=float)
    q_start[0] = 0.15
    with HardwareEmulator(q_start=q_start, seed=9) as hw:
        powered(hw)
        k = 0
        # drive to the home edge until the side bit flips, then back until it reads 0
        creep(hw, k, -60, lambda s: side_bit(s, k) == 1)
        creep(hw, k, 20, lambda s: side_bit(s, k) == 0)
        hw.write(A.HOME_LATCH_CARD0, 8, 0xF1)
        creep(hw, k, -20, lambda s: latch_bit(s, k) == 0)
        zero = hw.read(A.ENCODER[k], 16)  # the software zeroes its count here
        q_true = hw.plant.outputs().q[k]
        assert q_true == pytest.approx(HOME_Q[k], abs=2e-4)  # within a creep step
        # from now on the software's angle = count * 5e-6 pi + angle at home
        hw.write(A.SERVO_DRIVER[k], 16, 400)
        readings = [zero]
        for _ in range(30):
            hw.write(A.WATCHDOG_CARD0, 8, 0xFF)
            hw.advance(10)
            readings.append(hw.read(A.ENCODER[k], 16))
        total = 0
        for a, b in zip(readings, readings[1:]):
            total += (b - a + 32768) % 65536 - 32768
        q_soft = HOME_Q[k] + total * 5.0e-6 * math.pi   # io.md: one count, uncoupled joint
        assert q_soft == pytest.approx(hw.plant.outputs().q[k], abs=3e-4)
