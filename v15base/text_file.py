"""One way to read a text input file (a problem, setpoint, fault, scenario,
truth file or io script): the size checked before reading, UTF-8, no NUL
bytes; anything else is one error naming the file.

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "bad.toml"
>>> _ = p.write_bytes(b"\\xff\\xfe")
>>> read_text_file(p, 100, "a problem file")
Traceback (most recent call last):
  ...
v15base.errors.UserError: ...bad.toml: not a text file (not UTF-8)
"""

from __future__ import annotations

from pathlib import Path

from v15base.errors import UserError

__all__ = ["decode_text", "read_text_file"]


def read_text_file(path, max_bytes: int, what: str, error: type[UserError] = UserError) -> str:
    """The text of ``path``; ``error`` (a UserError class) names the file when
    it is missing or unreadable, longer than ``max_bytes`` (``what`` says what
    the file should be), not UTF-8, or holds NUL bytes."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise error(f"{p}: {size} bytes, more than {what} may hold ({max_bytes})")
        data = p.read_bytes()
    except OSError as exc:
        raise error(f"{p}: cannot read ({exc.strerror})") from None
    return decode_text(data, p, max_bytes, what, error)


def decode_text(data: bytes, source, max_bytes: int, what: str,
                error: type[UserError] = UserError) -> str:
    """``data`` (read from ``source``) as text, under the same rules."""
    if len(data) > max_bytes:
        raise error(f"{source}: {len(data)} bytes, more than {what} may hold ({max_bytes})")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{source}: not a text file (not UTF-8)") from None
    if "\x00" in text:
        raise error(f"{source}: not a text file (holds NUL bytes)")
    return text
