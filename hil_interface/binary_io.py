"""Binary inputs and outputs of the Reis I/O cards.

Inputs: 64 through solid-state relays, eight bytes at 0x00fc0201..0x00fc0208,
latched into the input bytes by writing 0 to a card's input latch (card 0
latches bytes 0x00fc0201-0x00fc0204, card 1 bytes 0x00fc0205-0x00fc0208). A set
bit is an active input. Outputs: 48, six bytes at 0x00fc0201..0x00fc0206
(card 0: 0x00fc0201-0x00fc0203, card 1: 0x00fc0204-0x00fc0206), written a byte
at a time.

>>> inputs = BinaryInputs()
>>> inputs.set("emergency_stop", True); inputs.set("power_fail", True)
>>> inputs.latch(0); inputs.read(0x00FC0201), inputs.read(0x00FC0202)
(1, 16)
"""

from __future__ import annotations

from hil_interface.addresses import BINARY_INPUTS, BINARY_OUTPUTS
from v15base.errors import UserError

__all__ = ["BinaryInputs", "BinaryOutputs", "FEEDBACK_INPUTS", "INPUT_BITS", "OUTPUT_BITS"]

# name -> (byte address, bit in the byte)
INPUT_BITS = {
    "emergency_stop": (0x00FC0201, 0),
    "air_off": (0x00FC0201, 1),
    "servo_off": (0x00FC0201, 2),
    "program_stop": (0x00FC0201, 3),
    "program_auto": (0x00FC0201, 4),
    "program_start": (0x00FC0201, 5),
    "error_acknowledge": (0x00FC0201, 6),
    "power_fail": (0x00FC0202, 4),      # system bit 12
    "servo_power": (0x00FC0202, 5),     # system bit 13: the relays' feedback contact (card 0's servo power)
    "cycle_enable": (0x00FC0203, 0),    # peripheral bit 16
}
OUTPUT_BITS = {
    "enable_controller": (0x00FC0201, 0),
    "program_stop_lamp": (0x00FC0201, 1),
    "error_lamp": (0x00FC0201, 2),
    "hour_meter": (0x00FC0201, 3),
    "program_start_lamp": (0x00FC0201, 4),
    "brake": (0x00FC0202, 3),           # system bit 11
    "gripper": (0x00FC0203, 0),         # peripheral bit 16: gripper line 1
}
# inputs the hardware drives itself (not the operator's or the world's to set)
FEEDBACK_INPUTS = ("servo_power",)
# the input bytes each card's latch captures
LATCHED_BYTES = (BINARY_INPUTS[:4], BINARY_INPUTS[4:])
OUTPUT_BYTES = (BINARY_OUTPUTS[:3], BINARY_OUTPUTS[3:])


def input_name(name: str) -> str:
    if name not in INPUT_BITS:
        raise UserError(f"unknown binary input {name!r}; known: {', '.join(INPUT_BITS)}")
    return name


class BinaryInputs:
    """Live input levels and the bytes latched from them."""

    def __init__(self) -> None:
        self.live = {name: False for name in INPUT_BITS}
        self.bytes = {a: 0 for a in BINARY_INPUTS}

    def set(self, name: str, level: bool) -> None:
        self.live[input_name(name)] = bool(level)

    def levels(self, forced: dict[str, bool] | None = None) -> dict[str, bool]:
        if not forced:
            return self.live
        return {**self.live, **forced}

    def latch(self, card: int, forced: dict[str, bool] | None = None) -> None:
        """Copy the live levels into the card's input bytes."""
        levels = self.levels(forced)
        for a in LATCHED_BYTES[card]:
            self.bytes[a] = 0
        for name, (a, bit) in INPUT_BITS.items():
            if a in LATCHED_BYTES[card] and levels[name]:
                self.bytes[a] |= 1 << bit

    def read(self, addr: int) -> int:
        return self.bytes[addr]


class BinaryOutputs:
    """The output bytes as last written."""

    def __init__(self) -> None:
        self.bytes = {a: 0 for a in BINARY_OUTPUTS}

    def write(self, addr: int, value: int) -> None:
        self.bytes[addr] = value & 0xFF

    def named(self) -> dict[str, bool]:
        return {name: bool(self.bytes[a] >> bit & 1) for name, (a, bit) in OUTPUT_BITS.items()}
