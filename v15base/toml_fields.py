"""The one validator of TOML fields: typed, checked access to one table of a
TOML file (robots.toml and its I/O tables, problem files, fault scenario
files): every value read is checked for its type and range, every error is
one line naming the file, the table and the key, and :meth:`Fields.done`
refuses keys nobody read (a misspelt key is an error, not a silent default).
:func:`is_number` and :func:`is_whole` are the same checks for one value (a
fault snippet's parameters).

Names: ``source: where: key`` (``sep=": "``, the default), or the dotted
``robots.v15.io.K_DAC`` of robots.toml (``source=""``, ``sep="."``); a file
format with names of its own overrides :meth:`Fields.name`.

>>> class Bad(ValueError): pass
>>> f = Fields("demo.toml", {"gain": 2, "name": "x"}, "[pi]", Bad)
>>> f.number("gain", minimum=0), f.string("name")
(2.0, 'x')
>>> f.integer("period_ms", 10)
10
>>> try:
...     Fields("demo.toml", {"gain": -1}, "[pi]", Bad).number("gain", minimum=0)
... except Bad as exc:
...     print(exc)
demo.toml: [pi]: gain: must be at least 0, got -1
>>> try:
...     Fields("", {"bits": 40}, "robots.v15.io", Bad, sep=".").integer("bits", maximum=16)
... except Bad as exc:
...     print(exc)
robots.v15.io.bits: must be at most 16, got 40
>>> is_whole(True), is_whole(3, 0, 31), is_number(float("nan"))
(False, True, False)
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Fields", "is_number", "is_whole"]


def _finite(v) -> bool:
    """A finite number that converts to a float (a 400-digit integer does not)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def is_number(v) -> bool:
    """A finite int or float of TOML (a boolean is not a number)."""
    return not isinstance(v, bool) and isinstance(v, (int, float)) and _finite(v)


def is_whole(v, minimum: int | None = None, maximum: int | None = None) -> bool:
    """A TOML integer (not a boolean, not 4.0) within [minimum, maximum]."""
    return (not isinstance(v, bool) and isinstance(v, int)
            and (minimum is None or v >= minimum) and (maximum is None or v <= maximum))


class Fields:
    """One table ``t`` of the file ``source``, known as ``where`` in messages;
    errors are raised as ``error`` (a :class:`~v15base.errors.UserError`
    subclass). A ``default`` of ``...`` means the key is required; a default
    given is returned as it is when the key is absent."""

    def __init__(self, source: str, table, where: str, error: type[Exception], *,
                 sep: str = ": ") -> None:
        self.source, self.where, self.error, self.sep = source, where, error, sep
        if not isinstance(table, dict):
            self.fail(None, f"expected a table, got {table!r}")
        self.t = table
        self.used: set[str] = set()

    def name(self, key) -> str:
        """How ``key`` of this table is named in a message."""
        if key is None:
            return self.where
        return f"{self.where}{self.sep}{key}" if self.where else str(key)

    def shape_text(self, shape) -> str:
        """An array's shape in a message: ``[3]``, ``[n, 3]`` (None: any length)."""
        return "[" + ", ".join("n" if s is None else str(s) for s in shape) + "]"

    def fail(self, key, msg: str):
        prefix = f"{self.source}: " if self.source else ""
        raise self.error(f"{prefix}{self.name(key)}: {msg}")

    def has(self, key: str) -> bool:
        return key in self.t

    def get(self, key: str, default=...):
        """The raw value of ``key`` (marked as read)."""
        self.used.add(key)
        if key not in self.t:
            if default is ...:
                self.fail(key, "missing")
            return default
        return self.t[key]

    def _given(self, key: str, default):
        """(value, True) if ``key`` is present, (default, False) if not."""
        present = key in self.t
        return self.get(key, default), present

    def number(self, key: str, default=..., *, positive=False, minimum=None,
               maximum=None) -> float:
        v, present = self._given(key, default)
        if not present:
            return v
        if not is_number(v):
            self.fail(key, f"expected a finite number, got {v!r}")
        if positive and v <= 0:
            self.fail(key, f"must be positive, got {v}")
        if minimum is not None and v < minimum:
            self.fail(key, f"must be at least {minimum}, got {v}")
        if maximum is not None and v > maximum:
            self.fail(key, f"must be at most {maximum}, got {v}")
        return float(v)

    def integer(self, key: str, default=..., *, minimum=None, maximum=None) -> int:
        v, present = self._given(key, default)
        if not present:
            return v
        if not is_whole(v):
            self.fail(key, f"expected a whole number, got {v!r}")
        if minimum is not None and v < minimum:
            self.fail(key, f"must be at least {minimum}, got {v}")
        if maximum is not None and v > maximum:
            self.fail(key, f"must be at most {maximum}, got {v}")
        return int(v)

    def boolean(self, key: str, default=...) -> bool:
        v, present = self._given(key, default)
        if present and not isinstance(v, bool):
            self.fail(key, f"expected true or false, got {v!r}")
        return v

    def string(self, key: str, default=..., choices=None) -> str:
        v, present = self._given(key, default)
        if not present:
            return v
        if not isinstance(v, str) or not v:
            self.fail(key, f"expected a string, got {v!r}")
        if choices is not None and v not in choices:
            self.fail(key, f"{v!r} is not one of {', '.join(map(repr, choices))}")
        return v

    def numbers(self, key: str, n: int | None = None, default=...) -> list[float]:
        v, present = self._given(key, default)
        if not present:
            return v
        if not isinstance(v, list) or not all(is_number(x) for x in v):
            self.fail(key, f"expected a list of finite numbers, got {v!r}")
        if n is not None and len(v) != n:
            self.fail(key, f"expected {n} numbers, got {len(v)}")
        return [float(x) for x in v]

    def integers(self, key: str, n: int | None = None, default=..., *, minimum=None,
                 maximum=None, what: str = "whole numbers") -> list[int]:
        """A list of ``n`` (any number if None) whole numbers within [minimum,
        maximum]; ``what`` names them in the message."""
        v, present = self._given(key, default)
        if not present:
            return v
        within = ("" if minimum is None or maximum is None else f" in {minimum}..{maximum}")
        if not isinstance(v, list) or not all(is_whole(x, minimum, maximum) for x in v):
            self.fail(key, f"expected a list of {what}{within}, got {v!r}")
        if n is not None and len(v) != n:
            self.fail(key, f"expected {n} {what}, got {len(v)}")
        return [int(x) for x in v]

    def booleans(self, key: str, n: int | None = None, default=...) -> list[bool]:
        v, present = self._given(key, default)
        if not present:
            return v
        if not isinstance(v, list) or not all(isinstance(x, bool) for x in v) or (
                n is not None and len(v) != n):
            self.fail(key, f"expected {n or 'a list of'} booleans, got {v!r}")
        return list(v)

    def array(self, key: str, shape: tuple, default=...) -> np.ndarray:
        """A finite float array of ``shape`` (None: a dimension of any length)."""
        v, present = self._given(key, default)
        if not present:
            return v
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError, OverflowError, RecursionError):
            self.fail(key, f"expected numbers, got {str(v)[:80]}")
        if a.ndim != len(shape) or any(s is not None and a.shape[i] != s
                                       for i, s in enumerate(shape)):
            self.fail(key, f"expected shape {self.shape_text(shape)}, "
                           f"got {self.shape_text(a.shape)}")
        if not np.all(np.isfinite(a)):
            self.fail(key, "values must be finite")
        return a

    def table(self, key: str, required: bool = False) -> "Fields":
        """The sub-table ``key`` (an empty one if it is absent and not
        ``required``), read through its own Fields (:meth:`child`)."""
        v = self.get(key, ... if required else None)
        if v is None:
            v = {}
        if not isinstance(v, dict):
            self.fail(key, f"expected a table, got {v!r}")
        return self.child(v, key)

    def child(self, table: dict, key: str) -> "Fields":
        """The Fields of the sub-table ``key`` (named as this table names its keys)."""
        return Fields(self.source, table, self.name(key), self.error, sep=self.sep)

    def done(self) -> None:
        """Refuse the keys of the table that nobody read."""
        extra = sorted(set(self.t) - self.used)
        if extra:
            self.fail(extra[0], "unknown field" + (f" (also: {', '.join(extra[1:])})"
                                                   if len(extra) > 1 else ""))
