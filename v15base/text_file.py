"""One way to read a text input file (a problem, setpoint, fault, scenario,
truth file or io script): a regular file (not a FIFO, a device, a socket or
a folder, which could block or never end), the size checked before reading,
UTF-8, no NUL bytes; anything else is one error naming the file.
:func:`regular_file` is the first of these checks, for the binary inputs
(recordings) too.

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "bad.toml"
>>> _ = p.write_bytes(b"\\xff\\xfe")
>>> read_text_file(p, 100, "a problem file")
Traceback (most recent call last):
  ...
v15base.errors.UserError: ...bad.toml: not a text file (not UTF-8)
"""

from __future__ import annotations

import json
import os
import stat
import tomllib
from pathlib import Path

from v15base.errors import UserError

__all__ = ["decode_text", "parse_json", "parse_toml", "read_text_file", "regular_file"]

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def regular_file(path, error: type[UserError] = UserError) -> os.stat_result:
    """The stat of ``path`` (symbolic links followed) if it is a regular
    file; ``error`` naming the file and what it is otherwise (nothing is
    opened: a FIFO without a writer would block the reader, a device never
    end).

    >>> regular_file("/dev/null")
    Traceback (most recent call last):
      ...
    v15base.errors.UserError: /dev/null: not a regular file (a character device)
    """
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise error(f"{p}: cannot read ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = next((name for test, name in _KINDS if test(st.st_mode)), "not a plain file")
        raise error(f"{p}: not a regular file ({kind})")
    return st


def read_text_file(path, max_bytes: int, what: str, error: type[UserError] = UserError) -> str:
    """The text of ``path``; ``error`` (a UserError class) names the file when
    it is missing, unreadable or not a regular file, longer than
    ``max_bytes`` (``what`` says what the file should be), not UTF-8, or
    holds NUL bytes."""
    p = Path(path)
    size = regular_file(p, error).st_size
    if size > max_bytes:
        raise error(f"{p}: {size} bytes, more than {what} may hold ({max_bytes})")
    try:
        with p.open("rb") as fh:
            data = fh.read(max_bytes + 1)       # grown since the stat: still bounded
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


def parse_toml(text: str, source, error: type[UserError] = UserError, what: str = "") -> dict:
    """The TOML document of ``text`` (read from ``source``); ``error``
    naming the source for text that is not TOML, nested too deeply, or holds
    a number Python will not convert (an integer of more than 4300 digits).

    >>> parse_toml("a = " + "9" * 5000, "f.toml")
    Traceback (most recent call last):
      ...
    v15base.errors.UserError: f.toml: not valid TOML (a number of more than 4300 digits)
    """
    where = f"{source}: {what}" if what else f"{source}: "
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where}not valid TOML ({exc})") from None
    except RecursionError:
        raise error(f"{where}not valid TOML (nested too deeply)") from None
    except ValueError:
        raise error(f"{where}not valid TOML (a number of more than 4300 digits)") from None


def parse_json(text: str, source, error: type[UserError] = UserError, what: str = ""):
    """The JSON value of ``text``, under the rules of :func:`parse_toml`
    (``json.JSONDecodeError`` passed on as it is: a caller may try TOML then)."""
    where = f"{source}: {what}" if what else f"{source}: "
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        raise
    except RecursionError:
        raise error(f"{where}JSON nested too deeply") from None
    except ValueError:
        raise error(f"{where}not valid JSON (a number of more than 4300 digits)") from None
