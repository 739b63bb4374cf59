"""The emulated bus's register map: registers declared as frozen dataclasses,
resolved by (address, width, direction); every other access is a
:class:`~hil_interface.registers.BusError` that names the address and
changes nothing.

A card declares its registers with read or write hooks; the map owns the
resolution and the error reasons, so a card implements only its registers.

>>> regs = RegisterMap([Register(0x100, 16, "r", "counter", lambda: 7)])
>>> regs.read(0x100, 16)
7
>>> regs.read(0x100, 8)
Traceback (most recent call last):
...
hil_interface.registers.BusError: bus error at 0x00000100: counter is a 16-bit register, not 8-bit
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable

from hil_interface.registers import (ADDRESS_MAX, DIRECTIONS, WIDTHS, BusError, BusErrorCode,
                                     check_value)

__all__ = ["Register", "RegisterMap", "Window"]


@dataclass(frozen=True)
class Register:
    """One (address, width, direction) of a device and its hook: a read hook
    takes nothing and returns the unsigned value; a write hook takes the
    unsigned value and raises :class:`BusError` (before changing anything) if it
    refuses it."""

    address: int
    width: int
    direction: str
    name: str
    hook: Callable
    description: str = ""
    checks_values: bool = False     # a write hook that may refuse a value (BusErrorCode.VALUE)

    def __post_init__(self) -> None:
        if not 0 <= self.address <= ADDRESS_MAX:
            raise ValueError(f"{self.name}: address {self.address:#x} outside 32 bits")
        if self.width not in WIDTHS:
            raise ValueError(f"{self.name}: width {self.width} is not 8 or 16")
        if self.direction not in DIRECTIONS:
            raise ValueError(f"{self.name}: direction {self.direction!r} is not 'r' or 'w'")
        if self.width == 16 and self.address % 2:
            raise ValueError(f"{self.name}: 16-bit register at odd address {self.address:#x}")
        if not callable(self.hook):
            raise ValueError(f"{self.name}: hook is not callable")


@dataclass(frozen=True)
class Window:
    """An address range a device occupies (for naming it in bus errors)."""

    start: int
    size: int
    device: str

    def __contains__(self, addr: int) -> bool:
        return self.start <= addr < self.start + self.size


class RegisterMap:
    """All registers of the emulated bus, resolved by (address, width, direction)."""

    def __init__(self, registers: Iterable[Register], windows: Iterable[Window] = ()) -> None:
        self._readers: dict[tuple[int, int], Callable[[], int]] = {}
        self._writers: dict[tuple[int, int], Callable[[int], None]] = {}
        self._by_address: dict[int, list[Register]] = {}
        self.registers: tuple[Register, ...] = tuple(registers)
        self.windows: tuple[Window, ...] = tuple(windows)
        for reg in self.registers:
            table = self._readers if reg.direction == "r" else self._writers
            key = (reg.address, reg.width)
            if key in table:
                other = next(r for r in self._by_address[reg.address]
                             if (r.width, r.direction) == (reg.width, reg.direction))
                raise ValueError(f"{reg.name} and {other.name} both claim "
                                 f"{reg.address:#010x}/{reg.width}/{reg.direction}")
            table[key] = reg.hook
            self._by_address.setdefault(reg.address, []).append(reg)
        self._certain = frozenset((r.address, r.width) for r in self.registers
                                  if r.direction == "w" and not r.checks_values)

    def read(self, addr: int, width: int) -> int:
        hook = self._readers.get((addr, width))
        if hook is None:
            raise self.refusal(addr, width, "r")
        return hook()

    def write(self, addr: int, width: int, value) -> None:
        hook = self._writers.get((addr, width))
        if hook is None:
            raise self.refusal(addr, width, "w")
        hook(check_value(addr, width, value))

    def certain_write(self, addr, width) -> bool:
        """A write of any value of this width (masked to it) succeeds: a
        writable register of that width whose hook refuses no value."""
        return (addr, width) in self._certain

    def refusal(self, addr, width, direction: str) -> BusError:
        """The bus error of an access that resolves to no register."""
        if isinstance(addr, bool) or not isinstance(addr, int) or not 0 <= addr <= ADDRESS_MAX:
            return BusError(addr if isinstance(addr, int) else 0,
                            f"address {addr!r} is not a 32-bit bus address", BusErrorCode.UNMAPPED)
        if width not in WIDTHS:
            return BusError(addr, f"width {width!r} is not 8 or 16", BusErrorCode.WIDTH)
        verb = "read" if direction == "r" else "write"
        if width == 16 and addr % 2:
            return BusError(addr, "misaligned: a 16-bit access needs an even address",
                            BusErrorCode.MISALIGNED)
        here = self._by_address.get(addr, [])
        same_dir = [r for r in here if r.direction == direction]
        if same_dir:
            r = same_dir[0]
            return BusError(addr, f"{r.name} is a {r.width}-bit register, not {width}-bit",
                            BusErrorCode.WIDTH)
        same_width = [r for r in here if r.width == width]
        if same_width:
            r = same_width[0]
            kind = "read-only" if r.direction == "r" else "write-only"
            return BusError(addr, f"{r.name} is {kind}: cannot {verb} it", BusErrorCode.DIRECTION)
        if here:
            r = here[0]
            kind = "read-only" if r.direction == "r" else "write-only"
            return BusError(addr, f"{r.name} is a {kind} {r.width}-bit register: "
                                  f"cannot {verb} {width} bits", BusErrorCode.DIRECTION)
        # a byte access inside a word register (its high or low byte)
        word = addr & ~1
        if width == 8 and any(r.width == 16 for r in self._by_address.get(word, [])):
            r = next(r for r in self._by_address[word] if r.width == 16)
            return BusError(addr, f"{r.name} is a 16-bit register: no byte access",
                            BusErrorCode.WIDTH)
        for w in self.windows:
            if addr in w:
                return BusError(addr, f"unmapped: {w.device} has no register at offset "
                                      f"{addr - w.start:#x}", BusErrorCode.UNMAPPED)
        return BusError(addr, "unmapped: no device answers at this address",
                        BusErrorCode.UNMAPPED)
