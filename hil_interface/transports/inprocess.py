"""Direct in-process calls into a HardwareEmulator: no frames, no tags - the
lean path of a lockstep run. CAN faults (frame drop / delay) do not apply
here; they act on the CAN transports."""

from __future__ import annotations

from typing import Sequence

from hil_interface.registers import WRITTEN, BusError, RegisterOp, RegisterRead, RegisterResult

__all__ = ["InProcessTransport"]


class InProcessTransport:
    """Runs each op on the emulator at once, in order."""

    def __init__(self, emulator) -> None:
        self.emulator = emulator
        self._map = emulator.map

    def exchange(self, ops: Sequence[RegisterOp]) -> list[RegisterResult]:
        m = self._map
        results = []
        append = results.append
        for op in ops:
            try:
                if op.__class__ is RegisterRead:
                    append(RegisterResult(m.read(op.addr, op.width)))
                else:
                    m.write(op.addr, op.width, op.value)
                    append(WRITTEN)
            except BusError as exc:
                append(RegisterResult(error=exc))
        return results

    def close(self) -> None:
        """The emulator belongs to the caller; nothing to release."""
