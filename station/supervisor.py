"""Starts the processes of a run and makes sure none outlives it.

- children are started with multiprocessing's "spawn" method (Zenoh does
  not survive fork; every child opens its own sessions), their stdout
  redirected to stderr (the supervisor's stdout carries ``--json``);
- a child's environment has ``CHILD_ENVIRONMENT`` where the supervisor's
  leaves it unset, applied in the child before it imports numpy (so the
  supervisor's own environment, which what it starts later inherits, stays
  as it is); ``V15_ZENOH_CREDENTIALS`` is the run's credentials file, so
  that every session it opens joins the run (docs/zenoh_layout.md, Trust
  boundary);
- a child ignores SIGINT (the terminal's Ctrl-C reaches the whole process
  group; the supervisor orders the shutdown), stops cleanly on SIGTERM and
  on its parent's death (PR_SET_PDEATHSIG, a parent-pid watch and the
  supervisor's liveliness token);
- :meth:`Supervisor.stop` stops the children in stages, in the given order
  (a stage: one child, or several stopped together): SIGTERM, a grace
  period, then SIGKILL, each by its pid; :meth:`kill_all`
  (and the ``with`` block's exit, and ``atexit``) kills whatever is left.
"""

from __future__ import annotations

import atexit
import contextlib
import multiprocessing as mp
import os
import signal
import sys
import time
from typing import TYPE_CHECKING

from hil_interface.zenoh_auth import CREDENTIALS_ENV
from station.processes import process_main
from runtime import startup
from v15base import log
from v15base.child_process import die_with_parent
from v15base.errors import UserError

if TYPE_CHECKING:       # a child unpickles the configuration after its environment is set
    from runtime.run_config import RunConfig

__all__ = ["CHILD_ENVIRONMENT", "ChildEnvironment", "Supervisor", "apply_environment",
           "child_main"]

_log = log.logger("station")

# OpenBLAS starts a worker thread per core when numpy loads, and they spin for a while:
# 60-80 ms of CPU time per process, on the two cores that the four processes share while
# they start (docs/runtime.md, Start-up); no process of a run multiplies matrices large
# enough for a second thread (its matrices are 3 x 3)
CHILD_ENVIRONMENT = {"OPENBLAS_NUM_THREADS": "1"}


def apply_environment(env: dict[str, str]) -> dict[str, str]:
    """In the child: the variables of ``env`` that its inherited environment
    leaves unset, set (a user's own setting stays); ``env``."""
    for key, value in env.items():
        os.environ.setdefault(key, value)
    return env


class ChildEnvironment:
    """Variables that a child sets first: it is the first argument of the
    child's entry point, so the child unpickles it - which applies it - before
    the run configuration, whose module imports numpy (this module imports
    nothing that does)."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = dict(env)

    def __reduce__(self):
        return apply_environment, (self.env,)


def child_main(name: str, environment: dict[str, str], config: RunConfig,
               spawned_at: float | None = None) -> None:
    """Entry point of a spawned child: the process ``name`` of the run
    (``environment``: what :class:`ChildEnvironment` applied; ``spawned_at``:
    the supervisor's monotonic time of the spawn)."""
    startup.set_spawned(spawned_at)
    startup.mark("interpreter")     # Python started, this module and its imports loaded
    log.configure(name)          # the level and the run's log file come through the environment
    spawner = mp.parent_process()
    parent = spawner.pid if spawner is not None else os.getppid()
    if config.supervised:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        die_with_parent(parent)     # from the first moment: start-up can take a while
        if os.getppid() != parent:  # the parent died before that
            os._exit(1)
    try:
        os.dup2(2, 1)            # keep the supervisor's stdout for its own output
    except OSError as exc:
        log.logger(name).debug("stdout not redirected to stderr (%s)", exc)
    sys.stdout = sys.stderr
    if config.credentials:
        # every session of the child (its CAN buses too) joins with the run's credentials
        os.environ[CREDENTIALS_ENV] = config.credentials
    code = 1
    try:
        main = process_main(name)
        startup.mark("imported")
        code = int(main(config) or 0)
    except KeyboardInterrupt:
        code = 130
    except UserError as exc:    # one line on stderr, the supervisor reports it
        log.logger(name).error("error: %s", exc, extra=log.SHOWN)
        code = 2
    except Exception:  # noqa: BLE001 - with its traceback on stderr; the exit is the same
        # (a normal interpreter exit would wait about 10 s for Zenoh's runtime)
        log.logger(name).exception("failed", extra=log.SHOWN)
        code = 1
    sys.stderr.flush()
    os._exit(code)


class Supervisor:
    """The child processes of one run, by name."""

    def __init__(self, config: RunConfig) -> None:
        self.config = config
        self._ctx = mp.get_context("spawn")
        self.procs: dict[str, mp.process.BaseProcess] = {}
        self.exit_codes: dict[str, int | None] = {}
        atexit.register(self.kill_all)

    def spawn(self, name: str) -> int:
        """Start process ``name``; its pid."""
        p = self._ctx.Process(target=child_main,
                              args=(name, ChildEnvironment(CHILD_ENVIRONMENT), self.config,
                                    time.monotonic()),
                              name=f"v15-{name}")
        p.start()
        self.procs[name] = p
        _log.info("%s started (pid %d)", name, p.pid)
        return p.pid

    def pid(self, name: str) -> int | None:
        p = self.procs.get(name)
        return None if p is None else p.pid

    def is_alive(self, name: str) -> bool:
        p = self.procs.get(name)
        return p is not None and p.is_alive()

    def exited(self) -> dict[str, int]:
        """Children that have exited, with their exit codes."""
        return {n: p.exitcode for n, p in self.procs.items() if p.exitcode is not None}

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Send ``sig`` to child ``name`` (tests kill processes mid-run)."""
        p = self.procs[name]
        if p.is_alive():
            os.kill(p.pid, sig)

    def stop(self, order, grace_s: float = 5.0) -> dict[str, int | None]:
        """Stop the children stage by stage; exit codes. ``order`` lists the
        stages: a name, or a tuple of names stopped together. Each process of a
        stage gets SIGTERM, then the stage waits for all of them (SIGKILL to any
        still running after ``grace_s``); the next stage starts when they have
        exited."""
        for stage in order:
            names = (stage,) if isinstance(stage, str) else tuple(stage)
            procs = {n: self.procs[n] for n in names if n in self.procs}
            for p in procs.values():
                if p.is_alive():
                    with contextlib.suppress(ProcessLookupError):    # it exited meanwhile
                        os.kill(p.pid, signal.SIGTERM)
            deadline = time.monotonic() + grace_s
            for p in procs.values():
                p.join(max(0.0, deadline - time.monotonic()))
            for p in procs.values():
                if p.is_alive():
                    with contextlib.suppress(ProcessLookupError):    # it exited meanwhile
                        os.kill(p.pid, signal.SIGKILL)
                    p.join(5.0)
            for name, p in procs.items():
                self.exit_codes[name] = p.exitcode
                _log.info("%s stopped (exit code %s)", name, p.exitcode)
        return dict(self.exit_codes)

    def kill_all(self) -> None:
        """SIGKILL every child still running, by pid, and reap it (also from a
        signal handler: no lock; children are added by the main thread only)."""
        for name, p in list(self.procs.items()):
            # gone already, or closed or never started (multiprocessing's ValueError and
            # AssertionError): nothing is left to kill or reap
            with contextlib.suppress(ProcessLookupError, ValueError, AssertionError):
                if p.is_alive():
                    os.kill(p.pid, signal.SIGKILL)
                p.join(5.0)
                self.exit_codes.setdefault(name, p.exitcode)

    def close(self) -> None:
        self.kill_all()
        atexit.unregister(self.kill_all)

    def __enter__(self) -> "Supervisor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

