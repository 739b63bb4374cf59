"""The controller's side of the register bus: read and write registers through
a transport, one at a time or pipelined.

An op is a :class:`~hil_interface.registers.RegisterRead` or
:class:`~hil_interface.registers.RegisterWrite`; its result a
:class:`~hil_interface.registers.RegisterResult`: the value read (unsigned;
None for a write) or the :class:`~hil_interface.registers.BusError` that
failed it (per transaction, not raised; a lost frame is a bus error that
``timed_out``). :meth:`RegisterClient.transact` hands all its ops to the
transport at once: over CAN they are all sent before any reply is awaited,
and matched by tag.

::

    client = RegisterClient(InProcessTransport(HardwareEmulator()))
    client.transact([RegisterRead(0x00FC0301, 8), RegisterWrite(0x00FC0301, 8, 0xFF),
                     RegisterRead(0x00FC0301, 16)])
    # -> [RegisterResult(value=8, error=None), RegisterResult(value=None, error=None),
    #     RegisterResult(value=None, error=BusError('bus error at 0x00fc0301: misaligned: ...'))]
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol, Sequence

from hil_interface.registers import (BusError, RegisterOp, RegisterRead, RegisterResult,
                                     RegisterWrite)
from v15base.errors import UserError

__all__ = ["READY_PROBE_TIMEOUT_S", "ClientStats", "RegisterClient", "Transport"]


# how long one readiness probe of a process that starts waits for the emulator
# (docs/runtime.md, Start-up): a probe sent before the emulator listened is lost, the
# next one goes out this much later
READY_PROBE_TIMEOUT_S = 0.025

class Transport(Protocol):
    def exchange(self, ops: Sequence[RegisterOp]) -> list[RegisterResult]: ...

    def close(self) -> None: ...


@dataclass
class ClientStats:
    transactions: int = 0
    bus_errors: int = 0   # failed accesses, timeouts included
    timeouts: int = 0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class RegisterClient:
    """Register reads and writes over a transport (in-process, virtual CAN, Zenoh CAN)."""

    def __init__(self, transport: Transport) -> None:
        self.transport = transport
        self.stats = ClientStats()

    def transact(self, ops: Sequence[RegisterOp]) -> list[RegisterResult]:
        """Run the ops (pipelined); one result per op, in order."""
        for i, op in enumerate(ops):
            if op.__class__ is not RegisterRead and op.__class__ is not RegisterWrite:
                raise UserError(f"op #{i + 1} {op!r}: expected a RegisterRead or RegisterWrite")
        results = self.transport.exchange(ops)
        st = self.stats
        st.transactions += len(ops)
        for r in results:
            error = r.error
            if error is not None:
                st.bus_errors += 1
                if error.timed_out:
                    st.timeouts += 1
        return results

    def read(self, addr: int, width: int) -> int:
        """The value read; raises :class:`BusError` if refused or lost."""
        return self.transact([RegisterRead(addr, width)])[0].checked()

    def write(self, addr: int, width: int, value: int) -> None:
        """Write; raises :class:`BusError` if refused or lost."""
        self.transact([RegisterWrite(addr, width, value)])[0].checked()

    def wait_ready(self, timeout_s: float = 10.0,
                   probe: RegisterRead = RegisterRead(0x00FC0301, 8),
                   probe_timeout_s: float | None = None) -> float:
        """Repeat a harmless read until the emulator answers (a transport that
        connects to another process needs a moment); returns the seconds
        waited. Raises a :class:`BusError` that ``timed_out`` if it never
        answers. ``probe_timeout_s``: how long one probe waits for its answer
        (a transport with a ``timeout_s`` of its own; default that one). A
        probe sent before the emulator listened is lost, so a short one
        retries soon where the transport's own timeout (5 s in lockstep)
        would hold the start-up; a late answer to an earlier probe is
        discarded as stale, but it shows that the emulator listens: the
        probes after it wait the transport's own timeout (a loaded machine
        may answer later than a short probe waits)."""
        t0 = time.monotonic()
        own = getattr(self.transport, "timeout_s", None)
        short = probe_timeout_s is not None and own is not None and probe_timeout_s < own
        if short:
            self.transport.timeout_s = probe_timeout_s
        stats = getattr(self.transport, "stats", None)
        stale = getattr(stats, "stale", None)
        try:
            while True:
                error = self.transport.exchange([probe])[0].error
                if error is None or not error.timed_out:
                    return time.monotonic() - t0
                if short and stale is not None and stats.stale > stale:
                    self.transport.timeout_s = own        # it answers, late
                if time.monotonic() - t0 > timeout_s:
                    raise BusError.no_response(probe.addr,
                                               f"emulator did not answer within {timeout_s} s")
        finally:
            if short:
                self.transport.timeout_s = own

    def close(self) -> None:
        close = getattr(self.transport, "close", None)
        if close is not None:
            close()

    def __enter__(self) -> "RegisterClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
