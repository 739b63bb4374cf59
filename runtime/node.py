"""What every process of a run has, written once: its Zenoh session (the one
configuration helper, a full mesh of loopback peers), a liveliness token, the
view of the other processes' tokens, events and stats, the 1 ms time stamp,
its periodic tasks under the run's time mode, request servers, a control
queryable, and a clean stop (SIGTERM, a ``stop`` request, the supervisor's
death).

A process's ``main(config)`` builds a :class:`Node`, declares its tasks,
queryables and subscriptions, and calls :meth:`Node.serve`, which reports the
process ready (its liveliness token), waits for the run's start, runs the
tasks until stopped, and tears everything down.
"""

from __future__ import annotations

import faulthandler
import gc
import os
import queue
import signal
import socket
import sys
import threading
import time
from typing import Callable

import msgspec
import zenoh

from hil_interface.zenoh_config import MESH_RETRY_MAX_MS, loopback_config
from runtime.lockstep_clock import ClockParticipant, SeqTracker
from runtime.messages import ControlRequest, MessageRefused, Start, convert, parse
from runtime import startup
from runtime.pacing import RealtimeScheduler, Task, set_priority
from runtime.run_config import RunConfig
from runtime.zenoh_layout import (CountedPublisher, Layout, RequestFailed, close_session, decode,
                                  decode_time, encode, qos, reply, request)
from v15base import log
from v15base.child_process import die_with_parent, watched_parent
from v15base.errors import UserError

__all__ = ["Node", "TimeStamp"]

_log = log.logger("runtime.node")

TEARDOWN_S = 4.0     # within the supervisor's 5 s grace before SIGKILL


def quiet_garbage_collector() -> None:
    """Keep the garbage collector from stalling a periodic task: everything
    allocated during start-up (modules, the FMU, models) moves to a permanent
    generation, so a full collection no longer walks it (tens of ms)."""
    gc.collect()
    gc.freeze()


class TimeStamp:
    """The run's 1 ms time stamp as this process knows it: the hardware's
    counter (``<p>/time``) in real time, the tick's time in lockstep."""

    def __init__(self) -> None:
        self.t_ms = 0

    def set(self, t_ms: int) -> None:
        if t_ms > self.t_ms:
            self.t_ms = int(t_ms)

    def now_ms(self) -> int:
        return self.t_ms


def _seq_of(payload) -> int | None:
    """The ``seq`` of a refused message, if it has one (it still counts)."""
    try:
        seq = decode(payload).get("seq")
    except UserError:
        return None
    return seq if isinstance(seq, int) and not isinstance(seq, bool) else None


class Node:
    """One process of a run (see the module text)."""

    def __init__(self, name: str, config: RunConfig) -> None:
        self.name = name
        self.log = log.logger(name)
        self.config = config
        self.layout = Layout(config.prefix)
        self.time = TimeStamp()
        self.tracker = SeqTracker(self.layout)
        self._zenoh = zenoh
        self._stop = threading.Event()
        self._entities: list = []
        self._workers: list[threading.Thread] = []
        self._counted: list[CountedPublisher] = []
        self._control: dict[str, Callable[[dict], dict]] = {}
        self._on_lost: list[Callable[[str], None]] = []
        self._on_back: list[Callable[[str], None]] = []
        self._lost: set[str] = set()
        self.alive: set[str] = set()
        self._alive_cond = threading.Condition()
        self._tasks: list[Task] = []
        self._stats_extra: list[Callable[[], dict]] = []
        self.executor = None
        self.image = None       # the process image of lockstep (hil_interface.process_image)
        self.start_message: dict | None = None
        self._start_event = threading.Event()
        self._teardown: list[Callable[[], None]] = []
        self._ready_token = None
        self._inboxes: dict[str, tuple[list, Callable, Callable | None]] = {}
        self._relayed: dict[str, Callable] = {}     # lockstep: relayed key -> its handler
        self._outbox: list = []                     # lockstep: relayed messages to send
        self._outbox_lock = threading.Lock()
        self.relay_sink = None      # the clock master's process: its relayed messages go there
        self._inbox_lock = threading.Lock()
        self._signalled = False
        listen, connect = config.ports.session(name)
        # no 0.5 s wait for peers not up yet: the others are found by their
        # liveliness tokens (the supervisor's is waited for below)
        self.session = zenoh.open(loopback_config(listen, connect, connect_wait_ms=0,
                                                  credentials=config.credentials,
                                                  retry_max_ms=MESH_RETRY_MAX_MS))
        startup.mark("session")
        self._events = self.counted(self.layout.events(name), "event")
        self._stats_pub = self.session.declare_publisher(self.layout.stats(name),
                                                      **qos("event", json=True))
        self._entities.append(self._stats_pub)
        self._entities.append(self.session.liveliness().declare_subscriber(
            self.layout.all_alive, self._on_alive, history=True))
        self._entities.append(self.session.declare_subscriber(self.layout.start, self._on_start))
        if not config.lockstep:
            self._entities.append(self.session.declare_subscriber(
                self.layout.time, lambda s: self.time.set(decode_time(s.payload))))
        self.queryable(self.layout.control(name), self._on_control)
        self.on_control("stats", lambda msg: self.stats())
        self.on_control("stop", self._stop_request)
        self.on_control("ping", lambda msg: {"ok": True, "process": name, "pid": os.getpid()})
        if config.supervised:
            # the supervisor (up before its children) records what this process
            # publishes from now on: connected to it, as the session's old
            # 0.5 s wait for its peers made sure (never longer than that)
            self.wait_alive(["supervisor"], 0.5)

    # ---- publishing ----

    def counted(self, key: str, kind: str = "data") -> CountedPublisher:
        """A counted publisher of this process (its counts go to lockstep)."""
        pub = CountedPublisher(self.session, key, kind)
        if self.config.lockstep and self.layout.relayed(key):
            pub.tap = self._relay_out       # also relayed through the clock
        self._counted.append(pub)
        return pub

    def counts(self) -> dict:
        return {p.key: p.count for p in self._counted}

    def event(self, kind: str, text: str, **fields) -> None:
        """A process event (also faults and operator messages)."""
        msg = {"t_ms": self.time.now_ms(), "process": self.name, "kind": kind, "text": text}
        msg.update(fields)
        self.log.info("t = %s ms: %s: %s", msg["t_ms"], kind, text)
        try:
            self._events.put(msg)
        except Exception as exc:  # noqa: BLE001 - a closing session loses the event, not the process
            self.log.info("event %s not sent (%s: %s): %s", kind, type(exc).__name__, exc, text)

    # ---- subscribing ----

    def subscribe(self, key: str, callback: Callable, consumed: bool = False,
                  schema: type | None = None, raw: bool = False,
                  refused: Callable[[MessageRefused, int | None], None] | None = None,
                  with_payload: bool = False) -> None:
        """Messages of ``key`` to ``callback`` (a zenoh thread: keep it
        short), decoded through ``schema`` (a type of :mod:`runtime.messages`:
        the callback gets the typed message; ``raw``: the checked dict; no
        schema: the dict). A message that does not fit is refused: one line
        to the log, and ``refused(error, seq)`` if given (in lockstep at the
        tick that may see it, as the callback would be); the process goes
        on. ``consumed``: lockstep ticks wait for this stream's announced
        count (the callback has run for every message counted).
        ``with_payload``: the callback gets the message's bytes too,
        ``callback(msg, payload)`` (to keep it as received)."""
        tracker = self.tracker
        if with_payload:
            given = callback
            callback = lambda item: given(*item)     # noqa: E731 - (msg, payload)
        # lockstep: a relayed stream comes with the ticks (the clock relays it,
        # in the order of its seq), no subscription of its own
        relayed = consumed and self.config.lockstep and self.layout.relayed(key)
        if consumed and not relayed:
            tracker.consume(key)
        held = consumed and self.config.lockstep and not relayed
        if held:
            self._inboxes[key] = ([], callback, refused)
            inbox_lock = self._inbox_lock

        def on_sample(sample) -> None:
            handle(str(sample.key_expr), sample.payload)

        def handle(sample_key: str, payload) -> None:
            try:
                if schema is None:
                    msg = decode(payload)
                    seq = msg.get("seq")
                elif raw:
                    msg = decode(payload)
                    seq = convert(msg, schema).seq
                else:
                    msg = parse(payload, schema)
                    seq = msg.seq
            except UserError as exc:
                seq = _seq_of(payload)
                _log.warning("%s: %s", key, exc)
                if not isinstance(exc, MessageRefused):
                    exc = MessageRefused(str(exc))
                if held and seq:
                    with inbox_lock:
                        self._inboxes[key][0].append((seq, exc))
                elif refused is not None:
                    refused(exc, seq)
                if seq:                       # counted: lockstep does not wait for it
                    tracker.note(sample_key, seq)
                return
            if not isinstance(seq, int):
                seq = 0
            if with_payload:
                msg = (msg, payload if isinstance(payload, bytes) else payload.to_bytes())
            if held:
                # lockstep: handed over by the tick that may see it (deliver)
                with inbox_lock:
                    self._inboxes[key][0].append((seq, msg))
            else:
                callback(msg)
            if seq:
                tracker.note(sample_key, seq)

        if relayed:
            self._relayed[key] = handle
        else:
            self._entities.append(self.session.declare_subscriber(key, on_sample))

    def take_relayed(self, inbox) -> None:
        """Lockstep: the relayed messages a tick brings (``(key, payload)`` in
        the order of their seq per stream) to their callbacks, stream by
        stream in the order of subscription."""
        by_key: dict[str, list] = {}
        for key, payload in inbox:
            by_key.setdefault(key, []).append(payload)
        for key, handle in self._relayed.items():
            for payload in by_key.get(key, ()):
                handle(key, bytes(payload))

    def relayed_keys(self) -> list[str]:
        return list(self._relayed)

    def _relay_out(self, key: str, payload: bytes) -> None:
        sink = self.relay_sink
        if sink is not None:
            sink(key, payload)
            return
        with self._outbox_lock:
            self._outbox.append((key, payload))

    def drain_outbox(self) -> list:
        """The relayed messages published since the last call, in order."""
        with self._outbox_lock:
            out, self._outbox = self._outbox, []
        return out

    def deliver(self, announced: dict) -> None:
        """Lockstep: hand the consumed messages a tick may see (seq up to the
        announced count) to their callbacks, in order; later ones wait."""
        for key, (inbox, callback, refused) in self._inboxes.items():
            limit = announced.get(key, 0)
            with self._inbox_lock:
                ready = [m for m in inbox if m[0] <= limit]
                inbox[:] = [m for m in inbox if m[0] > limit]
            ready.sort(key=lambda m: m[0])
            for seq, m in ready:
                if isinstance(m, MessageRefused):
                    if refused is not None:
                        refused(m, seq)
                else:
                    callback(m)

    # ---- requests ----

    def queryable(self, key: str, handler: Callable[[dict], object]) -> None:
        """Serve requests on ``key`` in a worker thread of their own:
        ``handler(message)`` returns a reply dict, or a list of dicts (one
        reply each), or an iterator of them; a UserError is answered as
        ``{"ok": false, "error": ...}``."""
        jobs: queue.Queue = queue.Queue()

        def worker() -> None:
            while True:
                query = jobs.get()
                if query is None:
                    return
                try:
                    try:
                        msg = decode(query.payload)
                        out = handler(msg)
                    except UserError as exc:
                        out = {"ok": False, "error": str(exc)}
                    except Exception as exc:  # noqa: BLE001 - the requester gets the reason
                        self.log.info("request %s failed", key, exc_info=True)
                        out = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
                    if isinstance(out, dict):
                        reply(query, key, out)
                    else:
                        for item in out:
                            reply(query, key, item)
                except Exception as exc:  # noqa: BLE001 - the session may be closing
                    self.log.info("request %s not answered (%s: %s)", key, type(exc).__name__, exc)
                finally:
                    try:
                        query.drop()
                    except Exception as exc:  # noqa: BLE001 - zenoh's own error types
                        self.log.debug("request %s not dropped (%s: %s)", key,
                                       type(exc).__name__, exc)

        t = threading.Thread(target=worker, name=f"{self.name}-serve-{key}", daemon=True)
        t.start()
        self._workers.append(t)
        self._entities.append(self.session.declare_queryable(key, jobs.put))
        self._teardown.append(lambda: jobs.put(None))

    def on_control(self, command: str, handler: Callable[[dict], dict]) -> None:
        self._control[command] = handler

    def _on_control(self, msg: dict) -> dict:
        command = convert(msg, ControlRequest).command
        handler = self._control.get(command)
        if handler is None:
            return {"ok": False, "error": "invalid request", "request": command,
                    "known": sorted(self._control)}
        out = handler(msg)
        out.setdefault("ok", True)
        return out

    def _stop_request(self, msg: dict) -> dict:
        threading.Thread(target=lambda: (time.sleep(0.05), self.stop()), daemon=True).start()
        return {"ok": True, "stopping": self.name}

    # ---- the other processes ----

    def _on_alive(self, sample) -> None:
        proc = str(sample.key_expr).rsplit("/", 1)[-1]
        if proc == self.name:
            return
        if sample.kind == self._zenoh.SampleKind.DELETE:
            with self._alive_cond:
                self.alive.discard(proc)
                self._lost.add(proc)
                self._alive_cond.notify_all()
            self.tracker.forget(proc)
            if not self.config.lockstep:      # lockstep: at the tick that names it (clock)
                self._lost_callbacks(proc)
            if proc == "supervisor" and self.config.supervised:
                self.stop()
        else:
            with self._alive_cond:
                self.alive.add(proc)
                back = proc in self._lost
                self._lost.discard(proc)
                self._alive_cond.notify_all()
            self.tracker.revive(proc)
            if back:
                for fn in self._on_back:
                    fn(proc)

    def on_lost(self, fn: Callable[[str], None]) -> None:
        """``fn(process)`` when a process's liveliness token disappears (in
        lockstep: at the first tick the clock master names it lost)."""
        self._on_lost.append(fn)

    def _lost_callbacks(self, proc: str) -> None:
        for fn in self._on_lost:
            fn(proc)

    def on_back(self, fn: Callable[[str], None]) -> None:
        self._on_back.append(fn)

    def wait_alive(self, names, timeout_s: float) -> set[str]:
        """Wait until all ``names`` are alive; the ones still missing."""
        deadline = time.monotonic() + timeout_s
        with self._alive_cond:
            while True:
                missing = set(names) - self.alive
                left = deadline - time.monotonic()
                if not missing or left <= 0 or self._stop.is_set():
                    return missing
                self._alive_cond.wait(min(left, 0.1))

    # ---- tasks ----

    def add_task(self, task: Task) -> None:
        """A periodic task, run under the run's time mode (before or after the start)."""
        self._tasks.append(task)
        ex = self.executor
        if ex is not None:
            ex.add(task)

    def remove_task(self, name: str) -> None:
        self._tasks = [t for t in self._tasks if t.name != name]
        ex = self.executor
        if ex is not None:
            ex.remove(name)

    def set_task_period(self, name: str, period_ms: int) -> None:
        """A task's new period from its next tick (its statistics go on)."""
        task = next(t for t in self._tasks if t.name == name)
        ex = self.executor
        if ex is not None:
            ex.remove(name)
        task.period_ms = int(period_ms)
        task.phase_ms %= task.period_ms
        if ex is not None:
            ex.add(task)

    def task_stats(self) -> dict:
        seen = {t.name: t for t in self._tasks}
        ex = self.executor
        if isinstance(ex, RealtimeScheduler):
            for name, t in ex.finished.items():
                seen.setdefault(name, t)
        return {name: t.stats() for name, t in sorted(seen.items())}

    def add_stats(self, fn: Callable[[], dict]) -> None:
        self._stats_extra.append(fn)

    def stats(self) -> dict:
        d = {"process": self.name, "t_ms": self.time.now_ms(), "mode": self.config.mode,
             "tasks": self.task_stats(), "startup_s": startup.marks()}
        if self.image is not None:
            d["image"] = self.image.stats.as_dict()
        for fn in self._stats_extra:
            d.update(fn())
        return d

    # ---- start, run, stop ----

    def _on_start(self, sample) -> None:
        try:
            msg = parse(sample.payload, Start)
        except MessageRefused as exc:
            _log.warning("%s", exc)
            return
        self._accept_start(msg)

    def _accept_start(self, msg: Start) -> None:
        if self.start_message is None and msg.mode == self.config.mode:
            same_host = msg.host == socket.gethostname()
            if same_host and msg.epoch_monotonic is None:
                _log.warning("start message refused: epoch_monotonic: missing")
                return
            epoch = msg.epoch_monotonic if same_host else time.monotonic() + msg.lead_s
            self.start_message = dict(msgspec.structs.asdict(msg), epoch_local=epoch)
            self._start_event.set()
        elif msg.mode not in (None, self.config.mode):
            self.event("error", f"the run started in {msg.mode} mode, this process is "
                                f"configured for {self.config.mode}")

    def wait_start(self) -> dict | None:
        """The run's start message (also asked for, for a late joiner)."""
        while not self._stop.is_set():
            if self._start_event.wait(0.2):
                return self.start_message
            try:
                msg = convert(request(self.session, self.layout.start, {}, timeout_s=0.3), Start)
            except RequestFailed:
                continue
            except MessageRefused as exc:
                _log.warning("%s", exc)
                continue
            if msg.started:
                self._accept_start(msg)
        return None

    def declare_ready(self) -> None:
        """The liveliness token: the others see this process (and its death)."""
        if self._ready_token is None:
            startup.mark("built")
            self._ready_token = self.session.liveliness().declare_token(self.layout.alive(self.name))
            startup.mark("ready")
            _log.info("start-up (seconds since the spawn): %s", startup.timeline())

    def apply_priority(self) -> None:
        """Real time: change this process's niceness by ``config.nice``, and
        with ``config.rt_priority`` run it under SCHED_FIFO at that priority
        (both need the privilege; without it the process runs on at its
        normal priority, and says so)."""
        if self.config.lockstep:
            return
        # the Zenoh session's threads, started before this, are changed too
        failed = set_priority(self.config.nice, self.config.rt_priority)
        if failed:
            self.log.warning("%s; running at normal priority", failed)

    def _install_signals(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return

        # the handler wakes the watch through a pipe: no lock may be taken in
        # it (it runs in the main thread, possibly in the middle of a wait on
        # the very lock stop() needs), and a write to a pipe takes none
        self._signal_r, self._signal_w = os.pipe()
        os.set_blocking(self._signal_w, False)

        def on_signal(signum, frame) -> None:
            self._signalled = True
            try:
                os.write(self._signal_w, b"s")
            except BlockingIOError:     # the pipe is full: a wake-up already waits in it
                return

        signal.signal(signal.SIGTERM, on_signal)
        if self.config.supervised:
            # the supervisor stops the run in order on Ctrl-C; the terminal
            # sends SIGINT to the whole process group
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        else:
            signal.signal(signal.SIGINT, on_signal)
        threading.Thread(target=self._watch_signals, name=f"{self.name}-signals",
                         daemon=True).start()

    def _watch_signals(self) -> None:
        """Acts on a signal outside the handler, as soon as it comes (the
        close wakes it too)."""
        os.read(self._signal_r, 1)
        if self._signalled:
            self.stop()

    def _watch_parent(self) -> None:
        parent = watched_parent() or os.getppid()

        def watch() -> None:
            while not self._stop.wait(0.25):
                if os.getppid() != parent:
                    self.stop()
                    return

        threading.Thread(target=watch, name=f"{self.name}-parent-watch", daemon=True).start()

    def _publish_stats(self) -> None:
        while not self._stop.wait(self.config.stats_interval_s):
            try:
                self._stats_pub.put(encode(self.stats()))
            except Exception as exc:  # noqa: BLE001 - the session closing ends the stats
                self.log.debug("stats no longer published (%s: %s)", type(exc).__name__, exc)
                return

    def make_executor(self):
        """The executor of the run's time mode (after the start message)."""
        if self.config.lockstep:
            ex = ClockParticipant(self.session, self.layout, self.name, self.tracker, self.counts,
                                  self.time.set, self.config.task_timeout_s, self.event,
                                  deliver=self.deliver, on_lost=self._lost_callbacks,
                                  image=self.image, relay=self)
        else:
            ex = RealtimeScheduler(self.start_message["epoch_local"])
        return ex

    def serve(self, run: Callable[[], None] | None = None, ready: Callable[[], None] | None = None) -> int:
        """Ready, wait for the start, run the tasks (or ``run()``) until
        stopped, tear down. Returns the exit status."""
        self._install_signals()
        self.apply_priority()
        if self.config.supervised:
            die_with_parent()
            self._watch_parent()
        status = 0
        try:
            if self.config.lockstep and run is None:
                # lockstep tasks are registered with the master before ready
                self.executor = self.make_executor()
                for task in list(self._tasks):
                    self.executor.add(task)
                if self.image is not None and self.image.candidates:
                    self.executor.confirm_outputs(self.image.candidates)
            self.declare_ready()
            if ready is not None:
                ready()
            threading.Thread(target=self._publish_stats, name=f"{self.name}-stats",
                             daemon=True).start()
            if run is not None:
                run()
            else:
                if self.wait_start() is None:
                    return 0
                if not self.config.lockstep:
                    self.executor = self.make_executor()
                    for task in list(self._tasks):
                        self.executor.add(task)
                quiet_garbage_collector()
                self.event("started", f"{self.name} running ({self.config.mode})")
                runner = threading.Thread(target=self.executor.run, name=f"{self.name}-tasks",
                                          daemon=True)
                runner.start()
                while not self._stop.wait(0.1):
                    pass
                self.executor.stop()
                runner.join(timeout=2.0)
        except Exception as exc:  # noqa: BLE001 - reported, then the process ends
            self.event("error", f"{self.name} failed: {type(exc).__name__}: {exc}")
            self.log.exception("failed")
            status = 1
        finally:
            self.close()
        return status

    def stop(self) -> None:
        self._stop.set()
        self._exit_if_stuck()
        ex = self.executor
        if ex is not None:
            ex.stop()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def wait_stopped(self, timeout_s: float | None = None) -> bool:
        return self._stop.wait(timeout_s)

    def _exit_if_stuck(self, after_s: float = TEARDOWN_S) -> None:
        """A teardown that hangs (a blocked session, a thread that does not
        join) must not keep the process alive: after ``after_s`` the stacks
        go to stderr and the process exits with status 3."""
        if getattr(self, "_exit_timer", None) is not None:
            return

        def give_up() -> None:
            self.log.error("teardown did not finish within %g s; exiting (stacks follow)",
                           after_s)
            faulthandler.dump_traceback(file=sys.stderr)
            os._exit(3)

        self._exit_timer = threading.Timer(after_s, give_up)
        self._exit_timer.daemon = True
        self._exit_timer.start()

    def at_close(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` at teardown (before the session closes), last added first."""
        self._teardown.insert(0, fn)

    def close(self) -> None:
        self._stop.set()
        self._exit_if_stuck()
        w = getattr(self, "_signal_w", None)
        if w is not None:       # ends the signal watch (the pipe lives as long as the process)
            try:
                os.write(w, b"c")
            except OSError as exc:
                self.log.debug("signal watch not woken (%s)", exc)
        for fn in list(self._teardown):
            try:
                fn()
            except Exception:  # noqa: BLE001 - teardown goes on
                self.log.exception("a teardown step failed")
        self._teardown.clear()
        ex = self.executor
        if isinstance(ex, ClockParticipant):
            ex.close()
        tokens = [] if self._ready_token is None else [self._ready_token]
        close_session(self.session, tokens + self._entities + list(self._counted))
        self._entities.clear()
        self._exit_timer.cancel()
