"""The RTI-600 A/D card: 32 single-ended channels, 12 bits, bipolar +-10 V,
offset binary (0 = -10 V, 4095 = just under +10 V), unity gain.

Writing a channel number (unsigned short, 0-31) to the base address selects
the channel and starts a conversion; the channel's voltage is held at that
instant. Reading the base returns D15 (busy) set while converting (data bits
read 0 then), afterwards the 12-bit code.

Conversion delay in virtual time: a conversion takes ``conversion_us`` (13 us),
far below the emulator's 1 ms clock, so the delay is modelled by reads, not by
time: the first ``busy_reads`` reads after a select that happen at the same
virtual time see busy; any later read, or any read after virtual time has
advanced, sees the data. A software polling loop therefore sees the busy
sequence once, as on the card.

This module is the hardware's one conversion (volts to code); the control
software reads codes back to volts with its own calibration
(controller.calibration).

>>> code(0.0), code(-10.0), code(9.999), code(5.0), code(-12.0)
(2048, 0, 4095, 3072, 0)
"""

from __future__ import annotations

import math
from typing import Callable

from hil_interface.addresses import RTI600_BUSY, RTI600_CHANNELS
from hil_interface.registers import BusError, BusErrorCode

__all__ = ["BITS", "FULL_SCALE_V", "Rti600", "code"]

BITS = 12
FULL_SCALE_V = 10.0
_LSB = 2 * FULL_SCALE_V / (1 << BITS)


def code(voltage: float) -> int:
    """Offset-binary code of a voltage (truncating converter, clipped at the rails)."""
    c = math.floor((voltage + FULL_SCALE_V) / _LSB)
    return 0 if c < 0 else (4095 if c > 4095 else c)


class Rti600:
    """The card's conversion state.

    :param sample: channel -> voltage now (wired signals, faults applied).
    :param busy_reads: reads at the select's virtual time that see busy.
    """

    def __init__(self, sample: Callable[[int], float], busy_reads: int = 1) -> None:
        self._sample = sample
        self.busy_reads = int(busy_reads)
        self.channel: int | None = None
        self.data = 0
        self._busy_left = 0
        self._select_time = -1

    def select(self, value: int, now_ms: int, addr: int) -> None:
        if value >= RTI600_CHANNELS:
            raise BusError(addr, f"RTI-600 channel {value} does not exist "
                                 f"(0-{RTI600_CHANNELS - 1})",
                           BusErrorCode.VALUE)
        self.data = code(self._sample(value))
        self.channel = value
        self._busy_left = self.busy_reads
        self._select_time = now_ms

    def read(self, now_ms: int) -> int:
        if self._busy_left:
            if now_ms == self._select_time:
                self._busy_left -= 1
                return RTI600_BUSY
            self._busy_left = 0
        return self.data
