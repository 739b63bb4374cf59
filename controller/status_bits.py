"""The I/O bits area of CPU_2 (the status bits task's product): the cards'
status registers and the latched binary inputs decoded into named flags, and
the binary outputs the controller sets encoded into their bytes.

Bit assignments are io.md's, as the I/O emulator declares them
(:mod:`hil_interface.binary_io`, :mod:`hil_interface.addresses`).

>>> bits = IoBits.decode(status=(0x00, 0x08), inputs={0x00FC0201: 0x41, 0x00FC0202: 0, 0x00FC0203: 0})
>>> bits.watchdog_expired, bits.inputs["emergency_stop"], bits.inputs["error_acknowledge"]
(True, True, True)
>>> encode_outputs({"enable_controller": True, "brake": True, "gripper": False})
{16515585: 1, 16515586: 8, 16515587: 0}
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from controller.fault_codes import Fault
from hil_interface.addresses import STATUS_INTERFACE_FAILURE, STATUS_WATCHDOG
from hil_interface.binary_io import INPUT_BITS, OUTPUT_BITS

__all__ = ["INPUT_BYTES", "OUTPUT_BYTES", "IoBits", "encode_outputs"]

# the input and output bytes the controller uses (card 0's system and peripheral bytes)
INPUT_BYTES = tuple(sorted({a for a, _ in INPUT_BITS.values()}))
OUTPUT_BYTES = tuple(sorted({a for a, _ in OUTPUT_BITS.values()}))


@dataclass(frozen=True)
class IoBits:
    status: tuple[int, int]          # status register of card 0 and card 1
    inputs: Mapping[str, bool]       # binary input name -> level
    fatal: int = 0                   # Fault bits these flags call for

    @classmethod
    def decode(cls, status: tuple[int, int], inputs: Mapping[int, int]) -> "IoBits":
        levels = {name: bool(inputs[a] >> bit & 1) for name, (a, bit) in INPUT_BITS.items()}
        fatal = Fault(0)
        if levels["emergency_stop"]:
            fatal |= Fault.EMERGENCY_STOP
        if levels["power_fail"]:
            fatal |= Fault.POWER_FAIL
        if any(s & STATUS_INTERFACE_FAILURE for s in status):
            fatal |= Fault.INTERFACE_FAILURE
        if any(s & STATUS_WATCHDOG for s in status):
            fatal |= Fault.WATCHDOG
        return cls(tuple(status), levels, int(fatal))

    @property
    def interface_failure(self) -> bool:
        return any(s & STATUS_INTERFACE_FAILURE for s in self.status)

    @property
    def watchdog_expired(self) -> bool:
        return any(s & STATUS_WATCHDOG for s in self.status)

    def cards_with(self, mask: int) -> list[int]:
        return [c for c, s in enumerate(self.status) if s & mask]


def encode_outputs(levels: Mapping[str, bool]) -> dict[int, int]:
    """Output byte address -> value for the named levels (others 0)."""
    out = {a: 0 for a in OUTPUT_BYTES}
    for name, on in levels.items():
        a, bit = OUTPUT_BITS[name]
        if on:
            out[a] |= 1 << bit
    return out
