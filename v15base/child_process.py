"""What every child process of the project does first: die with its parent,
so that no process is left behind when the one that started it is killed,
even with SIGKILL (the run supervisor's processes, the planner's worker
pool)."""

from __future__ import annotations

import ctypes
import signal
import sys

from v15base.log import logger

__all__ = ["die_with_parent"]

PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """Linux: SIGTERM this process when its parent dies (elsewhere: nothing)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except OSError as exc:     # no glibc: the parent-pid watches remain
        logger("runtime").info("no death signal from the parent (%s)", exc)
