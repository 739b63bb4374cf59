"""Typed, checked access to one table of a TOML file (problem files, fault
scenario files): every value read is checked for its type and range, every
error names the file, the table and the key, and :meth:`Fields.done` refuses
keys nobody read (a misspelt key is an error, not a silent default).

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
"""

from __future__ import annotations

import math

__all__ = ["Fields"]


def _finite(v) -> bool:
    """A finite number that converts to a float (a 400-digit integer does not)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


class Fields:
    """One table ``t`` of the file ``source``, known as ``where`` in messages;
    errors are raised as ``error`` (a :class:`~v15base.errors.UserError`
    subclass). A ``default`` of ``...`` means the key is required; a default
    given is returned as it is when the key is absent."""

    def __init__(self, source: str, table, where: str, error: type[Exception]) -> None:
        self.source, self.where, self.error = source, where, error
        if not isinstance(table, dict):
            self.fail(None, f"expected a table, got {table!r}")
        self.t = table
        self.used: set[str] = set()

    def name(self, key) -> str:
        """How ``key`` of this table is named in a message."""
        return self.where if key is None else f"{self.where}: {key}"

    def fail(self, key, msg: str):
        raise self.error(f"{self.source}: {self.name(key)}: {msg}")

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
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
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
        if isinstance(v, bool) or not isinstance(v, int):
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
        if not isinstance(v, list) or not all(
                not isinstance(x, bool) and isinstance(x, (int, float)) and _finite(x)
                for x in v):
            self.fail(key, f"expected a list of finite numbers, got {v!r}")
        if n is not None and len(v) != n:
            self.fail(key, f"expected {n} numbers, got {len(v)}")
        return [float(x) for x in v]

    def done(self) -> None:
        """Refuse the keys of the table that nobody read."""
        extra = sorted(set(self.t) - self.used)
        if extra:
            self.fail(extra[0], "unknown field" + (f" (also: {', '.join(extra[1:])})"
                                                   if len(extra) > 1 else ""))
