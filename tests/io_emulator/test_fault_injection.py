"""Fault injection as configuration: every kind, its timing window, and the
validation of fault descriptions."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hil_interface import addresses as A
from io_emulator.fault_injection import FaultSpec, load_faults, parse_faults
from io_emulator.hardware import HardwareEmulator
from io_emulator.rti600 import code
from robot_model.parameters import robot_section
from v15base.errors import UserError

from .conftest import powered, run_powered

FILES = Path(__file__).resolve().parents[1] / "files" / "faults"
IO = robot_section("v15", "io")
HAND0 = A.HAND_CONTROLLER[0]
TACH1 = A.TACHOMETER[0]
LSB = 20 / 4096


def convert(hw, ch):
    hw.write(A.RTI600_BASE, 16, ch)
    hw.read(A.RTI600_BASE, 16)
    return hw.read(A.RTI600_BASE, 16)


def hand(hw, volts):
    hw.set_hand_controller([volts] + [0.0] * (len(A.HAND_CONTROLLER) - 1))


def test_adc_stuck_at_a_value_and_at_its_last_reading():
    with HardwareEmulator(faults=load_faults(FILES / "tach_stuck.toml")) as hw:
        powered(hw)
        hw.write(A.SERVO_DRIVER[0], 16, 300)
        run_powered(hw, 100)
        assert convert(hw, TACH1) == code(2.5)
        run_powered(hw, 40)
        assert convert(hw, TACH1) == code(2.5)
        run_powered(hw, 10)  # the window ends at 150 ms
        assert convert(hw, TACH1) != code(2.5)
    with HardwareEmulator() as hw:
        hand(hw, 3.0)
        hw.apply_faults([{"kind": "adc_stuck", "channel": HAND0}])
        hand(hw, -4.0)
        assert convert(hw, HAND0) == code(3.0)


def test_adc_offset(hw):
    hand(hw, 1.0)
    hw.apply_faults([{"kind": "adc_offset", "channel": HAND0, "offset_V": -0.5, "duration_ms": 10}])
    assert convert(hw, HAND0) == code(0.5)
    assert convert(hw, HAND0 + 1) == code(0.0)  # other channels untouched
    hw.advance(10)
    assert convert(hw, HAND0) == code(1.0)


def test_adc_drift(hw):
    hw.apply_faults([{"kind": "adc_drift", "channel": HAND0, "rate_V_per_s": 2.0, "start_ms": 100}])
    hw.advance(100)
    assert convert(hw, HAND0) == code(0.0)
    hw.advance(500)
    assert convert(hw, HAND0) == code(1.0)


def test_adc_noise(hw):
    hw.apply_faults([{"kind": "adc_noise", "channel": HAND0, "sigma_V": 0.2}])
    v = np.array([convert(hw, HAND0) * LSB - 10.0 for _ in range(2000)])
    assert v.std() == pytest.approx(0.2, rel=0.1)
    assert abs(v.mean() + LSB / 2) < 0.02


def test_encoder_missing_counts_are_lost_for_good(hw):
    powered(hw)
    hw.write(A.SERVO_DRIVER[0], 16, 400)
    run_powered(hw, 50)
    c0 = hw.read(A.ENCODER[0], 16)
    m0 = hw.plant.outputs().motor_angle[0]
    hw.apply_faults([{"kind": "encoder_missing", "joint": 1, "fraction": 0.25,
                      "duration_ms": 100}])
    run_powered(hw, 200)
    moved = (hw.plant.outputs().motor_angle[0] - m0) * IO["encoder_counts_per_rev"] / (2 * math.pi)
    counted = (hw.read(A.ENCODER[0], 16) - c0) % 65536
    # a quarter of the pulses of the first 100 ms are missing, and stay missing
    run_first = moved / 2  # constant speed over the 200 ms
    assert counted == pytest.approx(moved - 0.25 * run_first, rel=0.02)
    assert counted < moved - 100


def test_encoder_glitch_reads_off_while_it_lasts(hw):
    c0 = hw.read(A.ENCODER[1], 16)
    hw.apply_faults([{"kind": "encoder_glitch", "joint": 2, "counts": -7, "duration_ms": 5}])
    assert hw.read(A.ENCODER[1], 16) == (c0 - 7) % 65536
    hw.advance(5)
    assert hw.read(A.ENCODER[1], 16) == c0


def test_interface_failure_sets_bit_0_and_cuts_power():
    with HardwareEmulator(faults=load_faults(FILES / "estop_and_interface.json")) as hw:
        powered(hw)
        run_powered(hw, 40)
        assert hw.read(A.STATUS_CARD0, 8) == A.STATUS_INTERFACE_FAILURE
        assert not hw.servo_powered
        run_powered(hw, 10)
        assert hw.read(A.STATUS_CARD0, 8) == 0
        assert not hw.servo_powered  # the failure opened the relays
        hw.write(A.SERVO_ENABLE_CARD0, 8, 1)
        assert hw.servo_powered
        # relays closed again while failing: power returns when the failure ends
        hw.apply_faults([{"kind": "interface_failure", "duration_ms": 10}])
        hw.write(A.SERVO_ENABLE_CARD0, 8, 1)
        assert not hw.servo_powered
        run_powered(hw, 10)
        assert hw.servo_powered


def test_binary_input_forced_inside_its_window():
    with HardwareEmulator(faults=load_faults(FILES / "estop_and_interface.json")) as hw:
        levels = []
        for _ in range(6):
            hw.write(A.BINARY_INPUT_LATCH_CARD0, 8, 0)
            levels.append(hw.read(0x00FC0201, 8) & 1)
            hw.advance(10)
        assert levels == [0, 0, 1, 1, 1, 0]


@pytest.mark.parametrize("name,byte,bit", [("power_fail", 0x00FC0202, 4), ("servo_off", 0x00FC0201, 2),
                                           ("air_off", 0x00FC0201, 1)])
def test_binary_input_kinds(hw, name, byte, bit):
    hw.apply_faults([{"kind": "binary_input", "name": name}])
    hw.write(A.BINARY_INPUT_LATCH_CARD0, 8, 0)
    assert hw.read(byte, 8) == 1 << bit


def test_force_noise_fault_sets_and_restores_the_level(hw):
    default = hw.force_board.noise_N
    hw.apply_faults([{"kind": "force_noise", "sigma_N": 10.0, "duration_ms": 20}])
    assert hw.force_board.noise_N == 10.0
    hw.advance(20)
    assert hw.force_board.noise_N == default == IO["force_noise_N"]


def test_can_faults_are_scheduled_like_the_others(hw):
    hw.apply_faults([{"kind": "can_drop", "probability": 0.5, "start_ms": 10, "duration_ms": 10},
                     {"kind": "can_delay", "delay_ms": 3}])
    assert [s.kind for g in hw.faults.active.values() for s in g] == ["can_delay"]
    hw.advance(10)
    assert len(hw.faults.of("can_drop")) == 1
    hw.advance(10)
    assert not hw.faults.of("can_drop")


@pytest.mark.parametrize("snippet,why", [
    ({"kind": "adc_offset", "channel": 3}, "missing parameter 'offset_V'"),
    ({"kind": "adc_offset", "channel": 40, "offset_V": 1}, "channel = 40"),
    ({"kind": "adc_offset", "channel": 3, "offset_V": 1, "gain": 2}, "unknown parameter 'gain'"),
    ({"kind": "encoder_missing", "joint": 4, "fraction": 0.1}, "joint = 4"),
    ({"kind": "encoder_missing", "joint": 1, "fraction": 1.5}, "fraction = 1.5"),
    ({"kind": "can_drop"}, "exactly one"),
    ({"kind": "can_drop", "every": 2, "probability": 0.1}, "exactly one"),
    ({"kind": "binary_input", "name": "estop"}, "name = 'estop'"),
    ({"kind": "adc_noise", "channel": 1, "sigma_V": 0.1, "duration_ms": 0}, "at least 1"),
    ({"kind": "adc_noise", "channel": 1, "sigma_V": 0.1, "start_ms": -5}, "start_ms = -5"),
    ({"kind": "nope"}, "unknown"),
    ("adc_stuck", "expected a table"),
])
def test_bad_snippets_are_refused_naming_what_is_wrong(snippet, why):
    with pytest.raises(UserError, match=why):
        FaultSpec.parse(snippet)


def test_a_bad_file_applies_nothing(hw):
    with pytest.raises(UserError, match=r"bad_kind.toml: fault #2: fault kind 'encoder_explodes'"):
        hw.apply_faults(load_faults(FILES / "bad_kind.toml"))
    with pytest.raises(UserError, match="fault #2"):
        hw.apply_faults([{"kind": "adc_offset", "channel": 1, "offset_V": 1},
                         {"kind": "adc_offset", "channel": 1}])
    assert hw.faults.specs == [] and not hw.faults.active


def test_a_window_already_past_is_refused(hw):
    hw.advance(100)
    with pytest.raises(UserError, match="already passed"):
        hw.apply_faults([{"kind": "adc_offset", "channel": 1, "offset_V": 1, "start_ms": 10,
                          "duration_ms": 20}])


def test_text_forms():
    toml = '[[fault]]\nkind = "can_delay"\ndelay_ms = 4\n'
    js = '[{"kind": "can_delay", "delay_ms": 4}]'
    assert parse_faults(toml) == parse_faults(js) == [FaultSpec("can_delay", {"delay_ms": 4})]
    with pytest.raises(UserError, match="not valid JSON .* or TOML"):
        parse_faults("[[fault]\nkind=")
    with pytest.raises(UserError, match="cannot read"):
        load_faults(FILES / "missing.toml")
