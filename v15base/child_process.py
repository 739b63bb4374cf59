"""What every child process of the project does first: die with its parent,
so that no process is left behind when the one that started it is killed,
even with SIGKILL (the run supervisor's processes, the planner's worker
pool).

Linux sends the parent-death signal of ``prctl(PR_SET_PDEATHSIG)`` when the
*thread* that started the process ends, not only when the parent process
does (prctl(2)). A supervisor started from a worker thread - the operator
page starts its system from one - would see its children stop the moment
that thread returned, before its ordered stop could switch the servo power
off through CPU_2. So the death signal is ``PARENT_DEATH_SIGNAL`` (SIGUSR1),
and its handler passes a SIGTERM on to this process only when the parent is
really gone (this process was handed to another parent); the end of the
spawning thread alone is ignored. The kernel sends the signal again at every
such hand-over, so the parent's own death later still arrives.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading

from v15base.log import logger

__all__ = ["PARENT_DEATH_SIGNAL", "die_with_parent", "watched_parent"]

PR_SET_PDEATHSIG = 1
PARENT_DEATH_SIGNAL = signal.SIGUSR1

_parent: int | None = None      # the parent process watched, once set up


def watched_parent() -> int | None:
    """The pid of the parent process :func:`die_with_parent` watches (None:
    not set up)."""
    return _parent


def die_with_parent(parent: int | None = None) -> None:
    """Linux: SIGTERM this process when its parent process (``parent``, by
    default the current one) dies; elsewhere, or outside the main thread
    (no signal handler can be set there): nothing, the parent-pid watches
    remain. The first call decides the parent: a later one (a process's own
    start after its entry point's) keeps it, so that a parent that died in
    between is not taken for the new one.

    The SIGTERM is sent by a Python handler, so it takes effect when the main
    thread next runs Python code (a C call that never returns would hold it
    back; none of the project's processes makes one)."""
    global _parent
    if not sys.platform.startswith("linux") or _parent is not None:
        return
    if threading.current_thread() is not threading.main_thread():
        logger("runtime").info("no death signal from the parent: not the main thread")
        return
    parent = os.getppid() if parent is None else int(parent)
    _parent = parent

    def on_parent_death(signum, frame) -> None:
        if os.getppid() != parent:        # handed over: the parent process is gone
            os.kill(os.getpid(), signal.SIGTERM)

    signal.signal(PARENT_DEATH_SIGNAL, on_parent_death)    # before the kernel may send it
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, PARENT_DEATH_SIGNAL, 0, 0, 0)
    except OSError as exc:     # no glibc: the parent-pid watches remain
        logger("runtime").info("no death signal from the parent (%s)", exc)
        return
    if os.getppid() != parent:     # it died before the death signal was set
        os.kill(os.getpid(), signal.SIGTERM)
