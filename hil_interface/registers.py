"""What both sides of the register bus agree on: access widths and
directions, the accesses themselves (:class:`RegisterRead`,
:class:`RegisterWrite`), their outcome (:class:`RegisterResult`), the one
error of a failed access (:class:`BusError`, with its :class:`BusErrorCode`)
and the value checks.

>>> RegisterRead(0x00FC0301, 8)
RegisterRead(addr=16515841, width=8)
>>> RegisterResult(error=BusError.no_response(0x00FC0301)).error.timed_out
True
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from v15base.errors import UserError

__all__ = [
    "ADDRESS_MAX",
    "BusError",
    "BusErrorCode",
    "DIRECTIONS",
    "RegisterOp",
    "RegisterRead",
    "RegisterResult",
    "RegisterWrite",
    "WIDTHS",
    "WRITTEN",
    "check_value",
    "signed",
]

WIDTHS = (8, 16)
DIRECTIONS = ("r", "w")
ADDRESS_MAX = 0xFFFFFFFF


class BusErrorCode(IntEnum):
    """Why an access was refused; carried in the CAN protocol's error responses."""

    UNMAPPED = 1
    MISALIGNED = 2
    WIDTH = 3
    DIRECTION = 4
    VALUE = 5
    MALFORMED = 6
    TIMEOUT = 7
    DEVICE = 8


CODE_TEXT = {
    BusErrorCode.UNMAPPED: "no register at this address",
    BusErrorCode.MISALIGNED: "misaligned 16-bit access",
    BusErrorCode.WIDTH: "wrong access width",
    BusErrorCode.DIRECTION: "wrong direction (read-only or write-only register)",
    BusErrorCode.VALUE: "value refused by the register",
    BusErrorCode.MALFORMED: "malformed frame",
    BusErrorCode.TIMEOUT: "no response (timeout)",
    BusErrorCode.DEVICE: "the device failed to serve the access (emulator fault, logged there)",
}


class BusError(UserError):
    """A failed bus access: the address and why (a refusal - nothing was
    changed - or no response within the transport's timeout,
    :attr:`timed_out`).

    :param addr: the address of the access.
    :param reason: what is wrong, in words.
    :param code: the :class:`BusErrorCode` (what the CAN protocol carries).
    """

    def __init__(self, addr: int, reason: str, code: BusErrorCode = BusErrorCode.UNMAPPED):
        self.addr = int(addr)
        self.reason = reason
        self.code = BusErrorCode(code)
        super().__init__(f"bus error at 0x{self.addr:08x}: {reason}")

    @property
    def timed_out(self) -> bool:
        """No response came (the access may or may not have been executed)."""
        return self.code is BusErrorCode.TIMEOUT

    def __reduce__(self):
        return (type(self), (self.addr, self.reason, self.code))

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, BusError)
                and (self.addr, self.reason, self.code) == (other.addr, other.reason, other.code))

    def __hash__(self) -> int:
        return hash((self.addr, self.reason, self.code))

    @classmethod
    def from_code(cls, addr: int, code: int) -> "BusError":
        """The error a remote side reported by code only."""
        try:
            code = BusErrorCode(code)
        except ValueError:
            return cls(addr, f"unknown bus error code {code}", BusErrorCode.MALFORMED)
        return cls(addr, CODE_TEXT[code], code)

    @classmethod
    def no_response(cls, addr: int, reason: str = CODE_TEXT[BusErrorCode.TIMEOUT]) -> "BusError":
        """No response to the access at ``addr`` within the transport's timeout."""
        return cls(addr, reason, BusErrorCode.TIMEOUT)


def _refuse(op, what: str) -> UserError:
    return UserError(f"{op!r}: {what}")


def _check_access(op) -> None:
    addr, width = op.addr, op.width
    if isinstance(addr, bool) or not isinstance(addr, int) or not 0 <= addr <= ADDRESS_MAX:
        raise _refuse(op, "address must be an integer in 0..0xFFFFFFFF")
    if width.__class__ is not int or width not in WIDTHS:   # 8.0 or True are not widths
        raise _refuse(op, "width must be 8 or 16")


@dataclass(frozen=True, slots=True)
class RegisterRead:
    """One bus read of ``width`` bits (8 or 16) at ``addr``; a malformed one
    is a UserError naming it."""

    addr: int
    width: int

    def __post_init__(self) -> None:
        _check_access(self)


@dataclass(frozen=True, slots=True)
class RegisterWrite:
    """One bus write of ``value`` (signed or unsigned, fitting ``width``
    bits) at ``addr``; a malformed one is a UserError naming it."""

    addr: int
    width: int
    value: int

    def __post_init__(self) -> None:
        addr, width, value = self.addr, self.width, self.value
        if (addr.__class__ is int and width.__class__ is int and value.__class__ is int
                and 0 <= addr <= ADDRESS_MAX and (width == 16 and -32768 <= value <= 0xFFFF
                                                  or width == 8 and -128 <= value <= 0xFF)):
            return   # the common case, checked in one go (a control cycle makes these)
        _check_access(self)
        lo, hi = -(1 << (width - 1)), (1 << width) - 1
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise _refuse(self, f"value must be an integer in {lo}..{hi}")


RegisterOp = RegisterRead | RegisterWrite


@dataclass(frozen=True, slots=True)
class RegisterResult:
    """The outcome of one access: the value read (unsigned; None for a
    write) or the :class:`BusError` that failed it."""

    value: int | None = None
    error: BusError | None = None

    @property
    def ok(self) -> bool:
        return self.error is None

    def checked(self) -> int | None:
        """The value read (None for a write); raises the :class:`BusError`."""
        if self.error is not None:
            raise self.error
        return self.value


WRITTEN = RegisterResult()     # the outcome of every write that succeeded


def signed(value: int, width: int = 16) -> int:
    """Two's complement reading of an unsigned bus value.

    >>> signed(0xFFFF), signed(0x7FFF), signed(0x80, 8)
    (-1, 32767, -128)
    """
    sign = 1 << (width - 1)
    return (value & (sign - 1)) - (value & sign)


def check_value(addr: int, width: int, value) -> int:
    """The unsigned bit pattern of a value written with this width; a value
    that does not fit (signed or unsigned) is refused."""
    if isinstance(value, bool) or not isinstance(value, int):
        if not isinstance(value, np.integer):
            raise BusError(addr, f"value {value!r} is not an integer", BusErrorCode.VALUE)
        value = int(value)
    lo, hi = -(1 << (width - 1)), (1 << width) - 1
    if not lo <= value <= hi:
        raise BusError(addr, f"value {value} does not fit {width} bits ({lo}..{hi})",
                       BusErrorCode.VALUE)
    return value & hi
