"""The RTI-600: channel select by writing the channel number, busy bit D15
for the conversion, 12-bit offset binary over +-10 V, 32 channels; the wired
signals (current monitors, divided tachometers, hand controller)."""

from __future__ import annotations

import math

import pytest

from hil_interface import addresses as A
from hil_interface.registers import BusError, BusErrorCode

from .conftest import powered, run_powered

HAND = A.HAND_CONTROLLER


def convert(hw, channel):
    hw.write(A.RTI600_BASE, 16, channel)
    first = hw.read(A.RTI600_BASE, 16)
    second = hw.read(A.RTI600_BASE, 16)
    return first, second


def test_busy_sequence(hw):
    first, second = convert(hw, HAND[0])
    assert first & A.RTI600_BUSY
    assert not second & A.RTI600_BUSY
    assert hw.read(A.RTI600_BASE, 16) == second  # data stays until the next select
    hw.write(A.RTI600_BASE, 16, HAND[0])
    hw.advance(1)                                # 13 us are long over
    assert not hw.read(A.RTI600_BASE, 16) & A.RTI600_BUSY


@pytest.mark.parametrize("volts,code", [(0.0, 2048), (-10.0, 0), (5.0, 3072), (-5.0, 1024),
                                        (9.99, 4093), (10.0, 4095), (12.0, 4095), (-11.0, 0),
                                        (20 / 4096 * 0.5, 2048), (20 / 4096 * 1.5, 2049)])
def test_offset_binary_scaling(hw, volts, code):
    # 12 bits over +-10 V: code = floor((v + 10 V) / (20 V / 4096)), clipped to 0..4095
    hw.set_hand_controller([volts] + [0.0] * (len(HAND) - 1))
    assert convert(hw, HAND[0])[1] == code


def test_all_32_channels_convert(hw):
    wired = set(A.CURRENT_MONITOR + A.TACHOMETER + HAND)
    for ch in range(32):
        code = convert(hw, ch)[1]
        assert 0 <= code <= 4095
        if ch not in wired:
            assert code == 2048  # nothing connected: 0 V
    with pytest.raises(BusError) as info:
        hw.write(A.RTI600_BASE, 16, 32)
    assert info.value.code == BusErrorCode.VALUE


def test_current_monitor_and_tachometer_channels(hw):
    powered(hw)
    for k, c in enumerate((300, -200, 150)):
        hw.write(A.SERVO_DRIVER[k], 16, c)
    run_powered(hw, 200)
    out = hw.plant.outputs()
    lsb = 20.0 / 4096
    for k in range(3):
        # current monitor: current in A = 4 x monitor volts
        v_cur = out.current[k] / 4.0
        code = convert(hw, A.CURRENT_MONITOR[k])[1]
        assert code * lsb - 10.0 == pytest.approx(v_cur, abs=lsb)
        # tachometer: 10 V per 1000 rpm, divided by 4
        rpm = out.motor_speed[k] * 60 / (2 * math.pi)
        v_tach = rpm / 1000 * 10 / 4
        code = convert(hw, A.TACHOMETER[k])[1]
        assert code * lsb - 10.0 == pytest.approx(v_tach, abs=lsb)
    assert abs(out.motor_speed[0]) > 10  # the signals are not trivially zero


def test_sample_is_held_at_the_select(hw):
    powered(hw)
    hw.write(A.SERVO_DRIVER[0], 16, 400)
    hw.write(A.RTI600_BASE, 16, A.TACHOMETER[0])
    run_powered(hw, 100)  # the motor speeds up, the held sample does not change
    assert hw.read(A.RTI600_BASE, 16) == 2048


def test_wrong_width_and_unmapped_offsets(hw):
    with pytest.raises(BusError) as info:
        hw.write(A.RTI600_BASE, 8, 1)
    assert info.value.code == BusErrorCode.WIDTH
    with pytest.raises(BusError, match="RTI-600"):
        hw.read(A.RTI600_BASE + 0xFE, 16)
