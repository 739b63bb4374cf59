"""Binary inputs (latched by writing 0 to the input latch) and outputs."""

from __future__ import annotations

import pytest

from hil_interface import addresses as A
from hil_interface.registers import BusError
from v15base.errors import UserError

# io.md: (byte, bit) of each named input / output
INPUTS = {
    "emergency_stop": (0x00FC0201, 0), "air_off": (0x00FC0201, 1), "servo_off": (0x00FC0201, 2),
    "program_stop": (0x00FC0201, 3), "program_auto": (0x00FC0201, 4),
    "program_start": (0x00FC0201, 5), "error_acknowledge": (0x00FC0201, 6),
    "power_fail": (0x00FC0202, 4), "cycle_enable": (0x00FC0203, 0),
}
OUTPUTS = {
    "enable_controller": (0x00FC0201, 0), "program_stop_lamp": (0x00FC0201, 1),
    "error_lamp": (0x00FC0201, 2), "hour_meter": (0x00FC0201, 3),
    "program_start_lamp": (0x00FC0201, 4), "brake": (0x00FC0202, 3), "gripper": (0x00FC0203, 0),
}


@pytest.mark.parametrize("name", list(INPUTS))
def test_each_input_lands_on_its_bit_after_a_latch(hw, name):
    byte, bit = INPUTS[name]
    hw.set_input(name, True)
    assert hw.read(byte, 8) == 0  # not latched yet
    hw.write(A.BINARY_INPUT_LATCH_CARD0, 8, 0)
    assert hw.read(byte, 8) == 1 << bit
    others = [a for a in A.BINARY_INPUTS if a != byte]
    assert all(hw.read(a, 8) == 0 for a in others)
    hw.set_input(name, False)
    assert hw.read(byte, 8) == 1 << bit  # holds until the next latch
    hw.write(A.BINARY_INPUT_LATCH_CARD0, 8, 0)
    assert hw.read(byte, 8) == 0


def test_latch_needs_a_written_zero_and_the_right_card(hw):
    hw.set_input("emergency_stop", True)
    hw.write(A.BINARY_INPUT_LATCH_CARD0, 8, 1)
    assert hw.read(0x00FC0201, 8) == 0
    hw.write(A.BINARY_INPUT_LATCH_CARD1, 8, 0)  # card 1 latches bytes 5-8 only
    assert hw.read(0x00FC0201, 8) == 0
    hw.write(A.BINARY_INPUT_LATCH_CARD0, 8, 0)
    assert hw.read(0x00FC0201, 8) == 1


@pytest.mark.parametrize("name", list(OUTPUTS))
def test_each_output_bit_has_its_name(hw, name):
    byte, bit = OUTPUTS[name]
    hw.write(byte, 8, 1 << bit)
    outs = hw.outputs()
    assert outs[name] is True
    assert [n for n, v in outs.items() if v] == [name]


def test_output_bytes_are_write_only_and_inputs_read_only(hw):
    hw.write(0x00FC0203, 8, 0x01)          # gripper
    assert hw.read(0x00FC0203, 8) == 0     # a read at the address reads the input byte
    for a in A.BINARY_OUTPUTS:
        hw.write(a, 8, 0xFF)
    with pytest.raises(BusError):
        hw.write(0x00FC0208, 8, 0)         # 48 outputs: six bytes


def test_unknown_input_is_refused(hw):
    with pytest.raises(UserError, match="unknown binary input 'estop'"):
        hw.set_input("estop", True)
