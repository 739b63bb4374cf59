"""The controller's side of the register bus: read and write registers through
a transport, one at a time or pipelined.

An op is ``("r", addr, width)`` or ``("w", addr, width, value)``; a result is
the value read (int, unsigned), None for a write, or a :class:`BusError`
instance (per transaction, not raised - a lost frame gives a
:class:`TransactionTimeout`). :meth:`RegisterClient.transact` hands all its ops
to the transport at once: over CAN they are all sent before any reply is
awaited, and matched by tag.

::

    client = RegisterClient(InProcessTransport(HardwareEmulator()))
    client.transact([("r", 0x00FC0301, 8), ("w", 0x00FC0301, 8, 0xFF), ("r", 0x00FC0301, 16)])
    # -> [8, None, BusError('bus error at 0x00fc0301: misaligned: ...')]
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol, Sequence

from hil_interface.registers import ADDRESS_MAX, BusError, BusErrorCode
from v15base.errors import UserError

__all__ = ["ClientStats", "RegisterClient", "TransactionTimeout", "Transport", "normalize_op"]


class TransactionTimeout(BusError):
    """No response to a transaction within the transport's timeout."""

    def __init__(self, addr: int, reason: str = "no response (timeout)",
                 code: BusErrorCode = BusErrorCode.TIMEOUT):
        super().__init__(addr, reason, code)


class Transport(Protocol):
    def exchange(self, ops: Sequence[tuple]) -> list: ...

    def close(self) -> None: ...


@dataclass
class ClientStats:
    transactions: int = 0
    bus_errors: int = 0   # refused accesses, timeouts included
    timeouts: int = 0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def normalize_op(op, index: int = 0) -> tuple:
    """A checked op tuple; a malformed op is a UserError naming it."""
    if type(op) is tuple and len(op) >= 3 and type(op[1]) is int and 0 <= op[1] <= ADDRESS_MAX:
        # the common well-formed cases, checked in one go
        width = op[2]
        if type(width) is not int:
            width = None  # 8.0 or True are not widths: the checks below name it
        if len(op) == 3 and op[0] == "r" and (width == 8 or width == 16):
            return op
        if len(op) == 4 and op[0] == "w" and type(op[3]) is int and (
                (width == 16 and -32768 <= op[3] <= 65535)
                or (width == 8 and -128 <= op[3] <= 255)):
            return op
    where = f"op #{index + 1} {op!r}"
    if not isinstance(op, (tuple, list)) or not op or op[0] not in ("r", "w"):
        raise UserError(f"{where}: expected ('r', addr, width) or ('w', addr, width, value)")
    n = 3 if op[0] == "r" else 4
    if len(op) != n:
        raise UserError(f"{where}: expected {n} elements")
    addr, width = op[1], op[2]
    if isinstance(addr, bool) or not isinstance(addr, int) or not 0 <= addr <= ADDRESS_MAX:
        raise UserError(f"{where}: address must be an integer in 0..0xFFFFFFFF")
    if type(width) is not int or width not in (8, 16):
        raise UserError(f"{where}: width must be 8 or 16")
    if n == 3:
        return ("r", addr, width)
    value = op[3]
    lo, hi = -(1 << (width - 1)), (1 << width) - 1
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise UserError(f"{where}: value must be an integer in {lo}..{hi}")
    return ("w", addr, width, value)


class RegisterClient:
    """Register reads and writes over a transport (in-process, virtual CAN, Zenoh CAN)."""

    def __init__(self, transport: Transport) -> None:
        self.transport = transport
        self.stats = ClientStats()
        self._checked: dict[tuple, tuple] = {}

    def transact(self, ops: Sequence[tuple]) -> list:
        """Run the ops (pipelined); one result per op, in order."""
        # a control cycle sends the same op tuples every period: remember the
        # ones already checked (exact int fields only, so 1.0 or True never
        # pass as a remembered 1)
        memo = self._checked
        checked = []
        for i, op in enumerate(ops):
            exact = (op.__class__ is tuple and len(op) > 2 and op[1].__class__ is int
                     and op[2].__class__ is int and op[-1].__class__ is int)
            c = memo.get(op) if exact else None
            if c is None:
                c = normalize_op(op, i)
                if exact:
                    if len(memo) >= 8192:
                        memo.clear()
                    memo[op] = c
            checked.append(c)
        results = self.transport.exchange(checked)
        st = self.stats
        st.transactions += len(checked)
        for r in results:
            if r is not None and type(r) is not int:
                if isinstance(r, BusError):
                    st.bus_errors += 1
                    if isinstance(r, TransactionTimeout):
                        st.timeouts += 1
        return results

    def read(self, addr: int, width: int) -> int:
        """The value read; raises :class:`BusError` if refused or lost."""
        r = self.transact([("r", addr, width)])[0]
        if isinstance(r, BusError):
            raise r
        return r

    def write(self, addr: int, width: int, value: int) -> None:
        """Write; raises :class:`BusError` if refused or lost."""
        r = self.transact([("w", addr, width, value)])[0]
        if isinstance(r, BusError):
            raise r

    def wait_ready(self, timeout_s: float = 10.0, probe: tuple = ("r", 0x00FC0301, 8)) -> float:
        """Repeat a harmless read until the emulator answers (a transport that
        connects to another process needs a moment); returns the seconds
        waited. Raises TransactionTimeout if it never answers."""
        t0 = time.monotonic()
        while True:
            r = self.transport.exchange([normalize_op(probe)])[0]
            if not isinstance(r, TransactionTimeout):
                return time.monotonic() - t0
            if time.monotonic() - t0 > timeout_s:
                raise TransactionTimeout(probe[1], f"emulator did not answer within {timeout_s} s")

    def close(self) -> None:
        close = getattr(self.transport, "close", None)
        if close is not None:
            close()

    def __enter__(self) -> "RegisterClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
