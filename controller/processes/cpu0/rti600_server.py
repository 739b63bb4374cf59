"""The RTI-600 A/D card server of CPU_0: OPEN, CLOSE, READ, LOOPREAD.

A channel is read as the card wants it: write the channel number to the base
address (select and start the conversion), then read the base until the busy
bit D15 is clear; all the channels of one reading go in one pipelined
exchange (select, read, read per channel - the second read sees the data at
the card's conversion time), with a follow-up read for a channel still busy.

READ ``{"channels": [..]}`` (default all 32) replies ``{"channels", "codes",
"volts"}``; a voltage is the middle of its code's interval (the software's
calibration, controller.calibration).
"""

from __future__ import annotations

from functools import lru_cache

from controller.processes.cpu0.device import DeviceServer
from hil_interface import addresses as A
from hil_interface.registers import BusError, RegisterRead, RegisterWrite
from v15base.errors import UserError

__all__ = ["Rti600Server", "channel_ops", "read_channels"]

CHANNELS = A.RTI600_CHANNELS
MAX_BUSY_POLLS = 8


def channel_ops(channels) -> tuple:
    """The pipelined exchange of one reading of ``channels``: per channel its
    select, then two reads of the base (the same tuple of the same ops for the
    same channels: a LOOPREAD makes it every cycle, and the process image
    compares it with the one it declared)."""
    return _channel_ops(tuple(int(ch) for ch in channels))


@lru_cache(maxsize=64)
def _channel_ops(channels: tuple[int, ...]) -> tuple:
    base = A.RTI600_BASE
    ops: list = []
    for ch in channels:
        ops += [RegisterWrite(base, 16, ch), RegisterRead(base, 16), RegisterRead(base, 16)]
    return tuple(ops)


def read_channels(client, channels) -> list[int]:
    """The 12-bit codes of ``channels`` (BusError if the card refuses)."""
    base = A.RTI600_BASE
    codes = []
    res = client.transact(channel_ops(channels))
    for i, ch in enumerate(channels):
        _, r1, r2 = [r.checked() for r in res[3 * i: 3 * i + 3]]
        value = r2 if not r2 & A.RTI600_BUSY else (r1 if not r1 & A.RTI600_BUSY else None)
        polls = 0
        while value is None:
            if polls >= MAX_BUSY_POLLS:
                raise BusError(base, f"RTI-600 channel {ch} stayed busy")
            r = client.transact([RegisterRead(base, 16)])[0].checked()
            value = None if r & A.RTI600_BUSY else r
            polls += 1
        codes.append(value & A.RTI600_DATA_MASK)
    return codes


class Rti600Server(DeviceServer):
    name = "rti600"
    label = "RTI-600 A/D card"

    def loop_transaction(self):
        return channel_ops(range(CHANNELS))

    def read(self, msg: dict) -> dict:
        chans = msg.get("channels", list(range(CHANNELS)))
        if not isinstance(chans, list) or not chans or not all(
                isinstance(c, int) and not isinstance(c, bool) and 0 <= c < CHANNELS for c in chans):
            raise UserError(f"READ channels = {chans!r}: a list of channel numbers 0-31")
        codes = read_channels(self.client, chans)
        return {"channels": list(chans), "codes": codes,
                "volts": [round(self.calibration.volts_of_code(c), 6) for c in codes]}
