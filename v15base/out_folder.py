"""Where a command's outputs go by default: ``out/<stem>-<time>/`` (out/ holds
the project's runs; git ignores it); a second folder in the same second gets
``-2``, ``-3``, ...

>>> default_out("report").parent.name
'out'
"""

from __future__ import annotations

import datetime
from pathlib import Path

__all__ = ["default_out"]


def default_out(stem: str) -> Path:
    """``out/<stem>-<time>/``, a folder that does not exist yet."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out, n = Path("out") / f"{stem}-{stamp}", 1
    while out.exists():
        n += 1
        out = Path("out") / f"{stem}-{stamp}-{n}"
    return out
