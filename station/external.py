"""``v15 run --external PROC``: an outside program plays CPU_0, CPU_1 or
CPU_2, knowing only the documented protocol. The supervisor does not start
that process; it watches for the program's traffic and stands in for what
the program does not do itself - the liveliness token the other processes
wait for:

- cpu0, cpu2: the program talks to the hardware over its CAN bus; the
  supervisor's own session on that bus sees the hardware's responses (a
  response means a request of the program);
- cpu1: the program publishes setpoints on ``<p>/cpu1/setpoint``.

The program joins with the run's credentials (the file that
:func:`endpoints` names and the supervisor prints): a session without them
is not admitted (docs/zenoh_layout.md, Trust boundary).

When the program is first seen, the supervisor declares ``<p>/alive/<proc>``
for it (the hardware then starts the run); when it has been silent for
``silence_s`` (0.5 s), the token is withdrawn, so the run records the loss
as it would a process's (the hardware's watchdog acts on its own).
docs/byo_controller.md.
"""

from __future__ import annotations

import logging
import threading
import time

import zenoh

from hil_interface.zenoh_config import loopback_config
from runtime.zenoh_layout import Layout

__all__ = ["ExternalWatch", "endpoints"]

log = logging.getLogger("v15.station")  # v15base.log names the loggers


def endpoints(config, name: str) -> dict:
    """Where the outside program playing ``name`` joins the run."""
    listen, connect = config.ports.session(name)
    out = {"listen": listen[0], "connect": connect, "credentials": config.credentials}
    if name in ("cpu0", "cpu2"):
        out["can"] = config.ports.can(name)
        out["can_channel"] = Layout(config.prefix).can_channel(name)
    return out


class ExternalWatch:
    """Activity of the outside programs of a run (see the module text)."""

    def __init__(self, config, session, silence_s: float = 0.5) -> None:
        self.config = config
        self.layout = Layout(config.prefix)
        self.session = session
        self.silence_s = float(silence_s)
        self.last_seen: dict[str, float] = {}
        self._tokens: dict[str, object] = {}
        self._sessions = []
        self._entities = []
        self._lock = threading.Lock()
        for name in config.external:
            if name in ("cpu0", "cpu2"):
                s = zenoh.open(loopback_config([], [config.ports.can(name)],
                                               credentials=config.credentials))
                self._sessions.append(s)
                key = f"{self.layout.can_channel(name)}/frames"
                self._entities.append(s.declare_subscriber(
                    key, lambda _sample, n=name: self.seen(n)))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="external-watch", daemon=True)
        self._thread.start()

    def seen(self, name: str) -> None:
        """Traffic of the program playing ``name``."""
        if name not in self.config.external:
            return
        with self._lock:
            first = name not in self.last_seen
            self.last_seen[name] = time.monotonic()
            if first or name not in self._tokens:
                self._tokens[name] = self.session.liveliness().declare_token(
                    self.layout.alive(name))
                log.info("external %s joined", name)

    def joined(self) -> set[str]:
        with self._lock:
            return set(self._tokens)

    def _watch(self) -> None:
        while not self._stop.wait(0.05):
            now = time.monotonic()
            with self._lock:
                for name, token in list(self._tokens.items()):
                    if now - self.last_seen.get(name, now) > self.silence_s:
                        del self._tokens[name]
                        try:
                            token.undeclare()
                        except Exception:  # noqa: BLE001 - the session may be closing
                            log.debug("token of %s already gone", name)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        with self._lock:
            for token in self._tokens.values():
                try:
                    token.undeclare()
                except Exception:  # noqa: BLE001
                    log.debug("token already gone")
            self._tokens.clear()
        for e in self._entities:
            try:
                e.undeclare()
            except Exception:  # noqa: BLE001
                log.debug("subscriber already gone")
        for s in self._sessions:
            try:
                s.close()
            except Exception:  # noqa: BLE001
                log.debug("session already closed")
        self._sessions.clear()
