"""Register scripts: explore the emulated hardware line by line in virtual
time (docs/io_script.md).

::

    # comment
    write ADDR WIDTH VALUE      bus write (WIDTH 8 or 16; ADDR, VALUE hex 0x... or decimal)
    read ADDR WIDTH             bus read
    advance MS                  run the plant and the cards MS milliseconds
    set-input NAME 0|1          a binary input's live level
    set-force FX FY FZ          external force on the tool point (N, base frame)
    fault KIND key=value ...    apply a fault now (see docs/faults.md)

The whole script is checked before anything runs; an error names the line.

>>> cmds = parse_script("write 0x00fc0301 8 0xff\\nadvance 10\\nread 0x00fc0301 8")
>>> [c.op for c in cmds]
['write', 'advance', 'read']
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Iterator

from hil_interface.binary_io import INPUT_BITS
from hil_interface.registers import ADDRESS_MAX, BusError, RegisterRead, RegisterWrite
from io_emulator.fault_injection import FaultSpec
from io_emulator.hardware import MAX_TOOL_FORCE_N
from v15base.errors import UserError

__all__ = ["Command", "parse_script", "run_script"]

ARITY = {"write": 3, "read": 2, "advance": 1, "set-input": 2, "set-force": 3}
# bounds (docs/io_script.md, "bounds")
MAX_ADVANCE_MS = 600_000        # one advance line: 10 min of virtual time
MAX_TOTAL_MS = 3_600_000        # a whole script: 1 h of virtual time
MAX_LINES = 100_000
MAX_TEXT = 4 * 1024 * 1024      # characters
VALUE_RANGE = (-(1 << 15), (1 << 16) - 1)    # a 16-bit register, signed or unsigned


@dataclass(frozen=True)
class Command:
    line: int
    op: str
    args: tuple


def _int(text: str, what: str) -> int:
    try:
        return int(text, 0)
    except ValueError:
        raise ValueError(f"{what} {text!r} is not a number (hex 0x... or decimal)") from None


def _fault_value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    with contextlib.suppress(ValueError):       # not an integer: a float, or text
        return int(text, 0)
    with contextlib.suppress(ValueError):       # not a number: the text itself
        v = float(text)
        if math.isfinite(v):
            return v
    return text


def _parse_line(words: list[str]) -> tuple:
    op = words[0]
    if op == "fault":
        if len(words) < 2:
            raise ValueError("fault: expected 'fault KIND key=value ...'")
        snippet = {"kind": words[1]}
        for w in words[2:]:
            key, eq, val = w.partition("=")
            if not eq or not key:
                raise ValueError(f"fault: {w!r} is not key=value")
            if key in snippet:
                raise ValueError(f"fault: {key} given twice")
            snippet[key] = _fault_value(val)
        try:
            return (FaultSpec.parse(snippet),)
        except UserError as exc:
            raise ValueError(str(exc)) from None
    if op not in ARITY:
        raise ValueError(f"unknown command {op!r}; known: {', '.join(list(ARITY) + ['fault'])}")
    if len(words) - 1 != ARITY[op]:
        raise ValueError(f"{op}: expected {ARITY[op]} argument(s), got {len(words) - 1}")
    a = words[1:]
    if op in ("write", "read"):
        addr = _int(a[0], "address")
        if not 0 <= addr <= ADDRESS_MAX:
            raise ValueError(f"address {a[0]} outside 0..0xFFFFFFFF")
        width = _int(a[1], "width")
        if width not in (8, 16):
            raise ValueError(f"width {a[1]} is not 8 or 16")
        if op == "read":
            return (RegisterRead(addr, width),)
        value = _int(a[2], "value")
        lo, hi = VALUE_RANGE if width == 16 else (-(1 << 7), (1 << 8) - 1)
        if not lo <= value <= hi:
            raise ValueError(f"value {a[2]} does not fit {width} bits ({lo}..{hi})")
        return (RegisterWrite(addr, width, value),)
    if op == "advance":
        ms = _int(a[0], "milliseconds")
        if ms < 0:
            raise ValueError(f"advance {ms}: cannot go back in time")
        if ms > MAX_ADVANCE_MS:
            raise ValueError(f"advance {ms}: more than {MAX_ADVANCE_MS} ms in one line")
        return (ms,)
    if op == "set-input":
        if a[0] not in INPUT_BITS:
            raise ValueError(f"unknown input {a[0]!r}; known: {', '.join(INPUT_BITS)}")
        if a[1] not in ("0", "1"):
            raise ValueError(f"set-input level {a[1]!r} is not 0 or 1")
        return (a[0], a[1] == "1")
    # set-force
    try:
        f = tuple(float(x) for x in a)
    except ValueError:
        raise ValueError(f"set-force: {' '.join(a)} are not three numbers (N)") from None
    if not all(math.isfinite(x) for x in f):
        raise ValueError("set-force: forces must be finite")
    if max(abs(x) for x in f) > MAX_TOOL_FORCE_N:
        raise ValueError(f"set-force: {' '.join(a)}: a force beyond +-{MAX_TOOL_FORCE_N:g} N")
    return f


def parse_script(text: str, source: str = "<script>") -> list[Command]:
    """Commands of a script; the first bad line is a UserError naming it."""
    if len(text) > MAX_TEXT:
        raise UserError(f"{source}: {len(text)} characters, more than a script may hold "
                        f"({MAX_TEXT})")
    if "\x00" in text:
        raise UserError(f"{source}: not a text file (holds NUL bytes)")
    commands = []
    total_ms = 0
    for n, raw in enumerate(text.splitlines(), start=1):
        if n > MAX_LINES:
            raise UserError(f"{source}:{n}: more than {MAX_LINES} lines")
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        words = line.split()
        try:
            args = _parse_line(words)
        except ValueError as exc:
            raise UserError(f"{source}:{n}: {exc}") from None
        if words[0] == "advance":
            total_ms += args[0]
            if total_ms > MAX_TOTAL_MS:
                raise UserError(f"{source}:{n}: the script's advances add up to more than "
                                f"{MAX_TOTAL_MS} ms")
        commands.append(Command(n, words[0], args))
    return commands


def run_script(commands: list[Command], emulator) -> Iterator[dict]:
    """Run the commands on the emulator; yield one record per read and per
    refused write, then a summary record ``{"summary": {...}}``."""
    reads = writes = refused = read_errors = 0
    for c in commands:
        if c.op == "read":
            (op,) = c.args
            reads += 1
            try:
                value = emulator.read(op.addr, op.width)
            except BusError as exc:
                read_errors += 1
                yield {"addr": op.addr, "error": exc.reason}
            else:
                yield {"addr": op.addr, "width": op.width, "value": value,
                       "t_ms": emulator.time_ms}
        elif c.op == "write":
            (op,) = c.args
            writes += 1
            try:
                emulator.write(op.addr, op.width, op.value)
            except BusError as exc:
                refused += 1
                yield {"addr": op.addr, "error": exc.reason}
        elif c.op == "advance":
            try:
                emulator.advance(c.args[0])
            except UserError as exc:
                raise UserError(f"line {c.line}: {exc}") from None
        elif c.op == "set-input":
            emulator.set_input(*c.args)
        elif c.op == "set-force":
            emulator.set_tool_force(c.args)
        elif c.op == "fault":
            try:
                emulator.apply_faults([c.args[0]])
            except UserError as exc:
                raise UserError(f"line {c.line}: {exc}") from None
    o = emulator.plant.outputs()
    yield {"summary": {
        "t_ms": emulator.time_ms,
        "reads": reads,
        "read_errors": read_errors,
        "writes": writes,
        "refused_writes": refused,
        "servo_powered": emulator.servo_powered,
        "q": [round(float(x), 9) for x in o.q],
        "outputs": emulator.outputs(),
    }}
