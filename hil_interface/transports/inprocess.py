"""Direct in-process calls into a HardwareEmulator: no frames, no tags - the
lean path of a lockstep run. CAN faults (frame drop / delay) do not apply
here; they act on the CAN transports."""

from __future__ import annotations

from typing import Sequence

from hil_interface.registers import BusError

__all__ = ["InProcessTransport"]


class InProcessTransport:
    """Runs each op on the emulator at once, in order."""

    def __init__(self, emulator) -> None:
        self.emulator = emulator
        self._map = emulator.map

    def exchange(self, ops: Sequence[tuple]) -> list:
        m = self._map
        results = []
        append = results.append
        for op in ops:
            try:
                if op[0] == "r":
                    append(m.read(op[1], op[2]))
                else:
                    m.write(op[1], op[2], op[3])
                    append(None)
            except BusError as exc:
                append(exc)
        return results

    def close(self) -> None:
        """The emulator belongs to the caller; nothing to release."""
