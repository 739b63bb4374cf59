"""Where a command's outputs go by default: ``out/<stem>-<time>/`` (out/ holds
the project's runs; git ignores it); a second folder in the same second gets
``-2``, ``-3``, ...; and :func:`output_file`, the check of an output file a
user names before any work is done for it.

>>> default_out("report").parent.name
'out'
"""

from __future__ import annotations

import datetime
import os
from pathlib import Path

from v15base.errors import UserError

__all__ = ["default_out", "output_file"]


def default_out(stem: str) -> Path:
    """``out/<stem>-<time>/``, a folder that does not exist yet."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out, n = Path("out") / f"{stem}-{stamp}", 1
    while out.exists():
        n += 1
        out = Path("out") / f"{stem}-{stamp}-{n}"
    return out


def output_file(path, what: str = "output file") -> Path:
    """``path`` if a file can be written there: not a folder, its folder
    existing (created if missing) and writable; a UserError naming the path
    otherwise, before anything is computed for it."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{p}: is a folder, not a {what} (name a file in it)")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{p}: its folder cannot be made ({exc.strerror})") from None
    if not p.parent.is_dir():
        raise UserError(f"{p}: {p.parent} is not a folder")
    if not os.access(p.parent, os.W_OK | os.X_OK):
        raise UserError(f"{p}: its folder {p.parent} is not writable")
    return p
