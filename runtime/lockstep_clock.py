"""Multi-process lockstep: the hardware process is the clock master and
advances virtual time only when every periodic task due at the current tick
has finished it - a run of several processes that is deterministic and as
fast as the machine allows.

Protocol (keys of :class:`~runtime.zenoh_layout.Layout`):

1. a process registers each periodic task (name, period, phase) with the
   master's ``clock/register`` queryable before it reports ready, and may add
   or remove tasks later (a registration made while a tick runs applies from
   the next tick on);
2. the master publishes the tick ``{"t_ms", "due": {process: [task, ...]},
   "seq": {stream: count}}`` to each process with a task due, on
   ``clock/tick/<process>`` (a process with nothing due is not woken), and
   waits for one ``clock/done``
   ``{"t_ms", "process", "seq": {...}}`` from every process named in ``due``
   (a process whose liveliness token disappears is no longer waited for:
   from then on every tick names it in ``"lost": [process, ...]``, and the
   participants act on a process's loss at the first tick that names it -
   never when their own liveliness notice happens to arrive - so the
   reaction to a dead process falls on the same virtual time in every run);
3. then it advances the emulator to the next time any task is due (one FMU
   call over the whole interval) and publishes the next tick.

What a task sees: ``seq`` holds, for every counted stream (setpoints, state,
device data, events, plant), how many messages had been published when the
previous tick ended. A participant waits until it has received that many on
each stream it consumes before it runs its tasks, so a task at tick t sees
exactly the messages of the ticks before t, whatever the network did: a
message sent in tick t is seen from the next tick on. That rule, not arrival
order, decides every input, which makes the run repeatable.

The process image (hil_interface.process_image): a done may declare, per
task, the transaction that task's next tick starts with (``"image": {task:
[[addr, width(, value)], ...] | null}``); the master has the hardware run it
when it publishes that tick, and the tick carries the results (``"image":
{task: [result, ...]}``); a done's ``"writes"`` are applied, in order,
before the clock moves on. The registers a process may batch writes to are
confirmed once by an ``"outputs"`` registration.

The clock as the hub: the periodic data streams (``Layout.relayed``: plant
truth, setpoints, state, CPU_0's device data) travel with the clock's own
messages. A done carries the relayed messages its process published in the
tick (``"data": [[key, message], ...]``, each message its own bytes); the
master hands them to the processes that consume them with their next tick
(``"inbox"``, declared with ``"consumes"`` at registration) and to the
recorder with the next mark (``"messages"``); its own (plant truth) likewise.
They are still published on their own keys too, for any other subscriber,
which costs little when there is none. At the end every registered process
gets its last inbox in a tick message with ``"finished": true`` (the
broadcast ``clock/finished`` carries the recorder's rest), and a process
sends what it published after that in a ``"final"`` done.

The recorder, which only needs the counts, gets them on ``clock/tick`` at
most once per ``mark_ms`` of virtual time (it writes the messages of all the
ticks up to a mark sorted by time stamp, so fewer marks give the same file).

At the end (``duration``) the master publishes ``clock/finished`` with the
final counts and stops ticking; it keeps serving the register protocol (the
shutdown's servo power-off).
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import msgspec
import zenoh

from runtime.messages import (Done, Finished, MessageRefused, Register, RegisterReply, Tick,
                              convert, parse)
from runtime.pacing import Task
from runtime.zenoh_layout import Layout, RequestFailed, qos, reply, request, undeclare
from v15base import log

__all__ = ["ClockMaster", "ClockParticipant", "SeqTracker", "tick_key"]

_log = log.logger("runtime.lockstep")


_encode = msgspec.json.encode    # the clock's messages (relayed messages stay their own bytes)


def _raw(data) -> list:
    """Relayed ``(key, payload)`` pairs as they go into a message: each payload its own bytes."""
    return [(key, msgspec.Raw(payload)) for key, payload in data]


def tick_key(layout: Layout, process: str) -> str:
    """The key of ``process``'s ticks: ``<p>/clock/tick/<process>``."""
    return f"{layout.tick}/{process}"


class SeqTracker:
    """Counts of the counted streams this process has received, and the wait
    for announced counts (lockstep inputs)."""

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self.received: dict[str, int] = {}
        self.consumed: set[str] = set()     # streams whose announced counts we wait for
        self.dead: set[str] = set()         # processes gone: their streams are not awaited
        self._cond = threading.Condition()

    def consume(self, key: str) -> None:
        self.consumed.add(key)

    def note(self, key: str, seq: int) -> None:
        with self._cond:
            if seq > self.received.get(key, 0):
                self.received[key] = seq
                self._cond.notify_all()

    def forget(self, process: str) -> None:
        with self._cond:
            self.dead.add(process)
            self._cond.notify_all()

    def revive(self, process: str) -> None:
        with self._cond:
            self.dead.discard(process)

    def missing(self, announced: dict, keys=None) -> dict:
        """{stream: (received, announced)} of the streams still short."""
        out = {}
        for key in (self.consumed if keys is None else keys):
            want = announced.get(key, 0)
            have = self.received.get(key, 0)
            if have < want and self.layout.owner(key) not in self.dead:
                out[key] = (have, want)
        return out

    def wait(self, announced: dict, timeout_s: float, keys=None) -> dict:
        """Wait until every consumed stream reached its announced count; the
        streams still short after ``timeout_s`` (empty: all there)."""
        if not self.missing(announced, keys):     # the common case: no wait, no lock
            return {}
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                short = self.missing(announced, keys)
                remaining = deadline - time.monotonic()
                if not short or remaining <= 0:
                    return short
                self._cond.wait(remaining)


class ClockMaster:
    """The clock of a lockstep run, in the hardware process.

    :param advance: advance virtual time by n ms (the emulator).
    :param on_time: called at every time the clock stops at, just after the
        tick is published (time stamp, plant samples: announced with the next
        tick).
    :param next_own: the next time after t at which ``on_time`` must run
        (the master's own schedule, e.g. plant samples).
    :param own_counts: the master process's own counted streams.
    :param event: ``event(kind, text)`` reports to the run's events.
    :param image: the process image's hardware side, or None (no image: every
        access goes through the register protocol): ``image.run(process, ops)``
        the results of a declared transaction now (None: not now),
        ``image.write(process, writes)`` the batched writes,
        ``image.confirm(process, outputs)`` the registers confirmed for them.
    """

    def __init__(self, session, layout: Layout, advance: Callable[[int], None],
                 on_time: Callable[[int], None], next_own: Callable[[int], int],
                 own_counts: Callable[[], dict], event: Callable[..., None],
                 duration_ms: int | None = None, task_timeout_s: float = 30.0,
                 mark_ms: int = 100, image=None) -> None:
        self._zenoh = zenoh
        self.image = image
        self.images: dict[tuple[str, str], list] = {}    # (process, task) -> declared ops
        self.consumes: dict[str, set[str]] = {}   # registered process -> relayed keys it consumes
        self.mail: dict[str, list] = {}            # process -> relayed messages for its next tick
        self.record_mail: list = []                # relayed messages for the recorder's next mark
        self.session = session
        self.layout = layout
        self.advance = advance
        self.on_time = on_time
        self.next_own = next_own
        self.own_counts = own_counts
        self.event = event
        self.duration_ms = duration_ms
        self.task_timeout_s = float(task_timeout_s)
        self.t_ms = 0
        self.ticks = 0
        self.tasks: dict[tuple[str, str], Task] = {}     # (process, task) -> Task
        self._pending: list[Register] = []
        self._lock = threading.Lock()
        self.seq: dict[str, int] = {}
        self.dead: set[str] = set()
        self.declared_lost: set[str] = set()   # gone, as announced with every tick
        self._step = threading.RLock()     # the clock's state: one thread moves it at a time
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._tick_t: int | None = None    # the tick whose dones are awaited
        self._waiting: set[str] = set()
        self._deadline = 0.0
        self._t_wait = 0.0
        self.finished = threading.Event()
        self.mark_ms = int(mark_ms)
        self._next_mark = 0
        self._tick_pub = session.declare_publisher(layout.tick, **qos("realtime", json=True))
        self._proc_pubs: dict[str, object] = {}     # process -> publisher of its ticks
        self._finished_pub = session.declare_publisher(layout.finished,
                                                       **qos("realtime", json=True))
        self._done_sub = session.declare_subscriber(layout.done, self._on_done)
        self._reg = session.declare_queryable(layout.register, self._on_register)
        self._alive = session.liveliness().declare_subscriber(layout.all_alive, self._on_alive,
                                                              history=True)
        # where the wall time of a run goes (benchmarks): waiting for the
        # tasks, advancing the plant, publishing
        self.wall = {"wait_s": 0.0, "advance_s": 0.0, "publish_s": 0.0}

    # ---- callbacks (zenoh threads) ----

    def _on_done(self, sample) -> None:
        try:
            msg = parse(sample.payload, Done)
        except MessageRefused as exc:       # refused; the tick waits on for a good one
            _log.warning("%s", exc)
            return
        if msg.final:
            # published after the run finished: to the recorder at once
            with self._lock:
                for key, raw in msg.data:
                    self._route(msg.process, key, raw)
            self._flush_record(self.t_ms)
            return
        with self._step:
            if msg.t_ms != self._tick_t or msg.process not in self._waiting:
                return
            if msg.data:
                with self._lock:
                    for key, raw in msg.data:
                        self._route(msg.process, key, raw)
            if self.image is not None:
                proc = msg.process
                if msg.writes:
                    self.image.write(proc, msg.writes)
                for task, ops in msg.image.items():
                    if ops is None:
                        self.images.pop((proc, task), None)
                    else:
                        self.images[(proc, task)] = ops
            self._merge(msg.seq)
            self._waiting.discard(msg.process)
            if not self._waiting:
                # the last done of the tick: advance and publish the next tick
                # here, without a hand-over to the master's thread
                self._tick_complete()

    def _on_alive(self, sample) -> None:
        proc = str(sample.key_expr).rsplit("/", 1)[-1]
        if sample.kind == self._zenoh.SampleKind.DELETE:
            with self._lock:
                self.dead.add(proc)
            self._wake.set()
        else:
            with self._lock:
                self.dead.discard(proc)
                self.declared_lost.discard(proc)

    def _on_register(self, query) -> None:
        try:
            msg = parse(query.payload, Register)
            if msg.op == "outputs":
                confirmed = ([] if self.image is None
                             else self.image.confirm(msg.process, msg.outputs))
                reply(query, self.layout.register, {"ok": True, "outputs": confirmed})
                return
            if msg.op == "add":
                if not isinstance(msg.period_ms, int):
                    raise MessageRefused("register message refused: period_ms: missing")
                Task(msg.task, msg.period_ms, lambda t: None, msg.phase_ms)   # validates
            with self._lock:
                self._pending.append(msg)
                if msg.op == "add":
                    self.consumes[msg.process] = set(msg.consumes)
                t = self.t_ms
            reply(query, self.layout.register, {"ok": True, "t_ms": t})
        except Exception as exc:  # noqa: BLE001 - answered, never raised into zenoh
            _log.info("task registration refused: %s: %s", type(exc).__name__, exc)
            reply(query, self.layout.register, {"ok": False, "error": str(exc)})
        finally:
            query.drop()

    # ---- the relay ----

    def _route(self, source: str | None, key: str, raw) -> None:
        """A relayed message to its consumers' mail and the recorder's (``_lock`` held)."""
        for proc, keys in self.consumes.items():
            if key in keys and proc != source:
                self.mail.setdefault(proc, []).append((key, raw))
        self.record_mail.append((key, raw))

    def relay_own(self, key: str, payload: bytes) -> None:
        """A relayed message of the master's own process (plant truth)."""
        with self._lock:
            self._route(None, key, msgspec.Raw(payload))
            late = self.finished.is_set()
        if late:
            self._flush_record(self.t_ms)

    def _flush_record(self, t: int) -> None:
        """After the finish: what the recorder has not had yet, in a mark of its own."""
        with self._lock:
            messages, self.record_mail = self.record_mail, []
        if messages:
            self._tick_pub.put(_encode({"t_ms": t, "due": {}, "seq": dict(self.seq),
                                        "messages": messages}))

    # ---- the loop ----

    def _apply_pending(self) -> None:
        if not self._pending and not self.dead:
            # the common case, seen without the lock (a registration arriving
            # meanwhile applies at the next call, as it would after the lock)
            return
        with self._lock:
            pending, self._pending = self._pending, []
            dead = set(self.dead)
        for msg in pending:
            key = (msg.process, msg.task)
            if msg.op == "add":
                self.tasks[key] = Task(key[1], msg.period_ms, lambda t: None, msg.phase_ms)
            else:
                self.tasks.pop(key, None)
                self.images.pop(key, None)
            for k, v in msg.seq.items():
                if v > self.seq.get(k, 0):
                    self.seq[k] = v
        gone = sorted({k[0] for k in self.tasks if k[0] in dead})
        for key in [k for k in self.tasks if k[0] in dead]:
            del self.tasks[key]
            self.images.pop(key, None)
        self._declare_lost(gone)

    def _declare_lost(self, procs) -> None:
        """Processes gone: named ``lost`` in every tick from now on, their
        tasks no longer waited for."""
        with self._lock:
            new = [p for p in procs if p not in self.declared_lost]
            self.declared_lost.update(new)
        for proc in new:
            with self._lock:
                self.mail.pop(proc, None)
            self.event("lost", f"{proc} is gone: lockstep continues without its tasks "
                               f"(t = {self.t_ms} ms)", process_lost=proc)

    def _merge(self, counts: dict) -> None:
        for k, v in counts.items():
            if v > self.seq.get(k, 0):
                self.seq[k] = v

    def run(self, stop: threading.Event) -> None:
        """Tick until the duration is reached or ``stop`` is set.

        The clock moves on in whichever thread completes a tick: the Zenoh
        thread that receives its last ``done`` advances the emulator and
        publishes the next tick at once. This thread starts the first tick
        and watches for processes gone, tasks timing out, and ``stop``."""
        self._stop = stop
        with self._step:
            self._start_tick(self.t_ms)
        while not self.finished.is_set():
            self._wake.wait(0.05)
            self._wake.clear()
            with self._step:
                if self.finished.is_set():
                    break
                if stop.is_set():
                    self._finish(self.t_ms)
                    break
                self._check_waiting()

    def _start_tick(self, t: int) -> None:
        """Stop the clock at t (called with ``_step`` held): publish the tick
        to the processes with a task due and return to wait for their dones;
        with nothing due, advance at once to the next stop."""
        end = self.duration_ms
        wall = self.wall
        clock = time.perf_counter
        while True:
            t0 = clock()
            if self._stop.is_set():
                self._finish(t)
                return
            self._apply_pending()
            if end is not None and t >= end:
                self.on_time(t)
                self._finish(t)
                return
            due: dict[str, list[str]] = {}
            for (proc, name), task in sorted(self.tasks.items()):
                if task.due(t):
                    due.setdefault(proc, []).append(name)
            if due:
                self._tick_t = t
                self._waiting = set(due)
                self._deadline = time.monotonic() + self.task_timeout_s
                self._publish_tick(t, due)
            # the master's own samples at t go out while the tasks run (off the
            # critical path); they are announced with the next tick
            self.on_time(t)
            self._merge(self.own_counts())
            self._t_wait = clock()
            wall["publish_s"] += self._t_wait - t0
            if due:
                # a process gone meanwhile: its liveliness notice wakes the
                # watcher (run), which stops waiting for it
                return
            t = self._advance_from(t)

    def _advance_from(self, t: int) -> int:
        """Advance the emulator from t to the next time any task (or the
        master itself) is due; returns that time."""
        t0 = time.perf_counter()
        self._apply_pending()
        nxt = self.next_own(t)
        for task in self.tasks.values():
            nxt = min(nxt, task.next_after(t))
        if self.duration_ms is not None:
            nxt = min(nxt, self.duration_ms)
        self.advance(nxt - t)
        self.t_ms = nxt
        self.wall["advance_s"] += time.perf_counter() - t0
        return nxt

    def _tick_complete(self) -> None:
        """Every process with a task due finished the tick (``_step`` held)."""
        self.wall["wait_s"] += time.perf_counter() - self._t_wait
        self.ticks += 1
        t = self._tick_t
        self._tick_t = None
        self._start_tick(self._advance_from(t))

    def _check_waiting(self) -> None:
        """Processes gone or too slow are no longer waited for (``_step`` held)."""
        waiting = self._waiting
        t = self._tick_t
        if t is None or not waiting:
            return
        with self._lock:
            gone = waiting & self.dead
        self._declare_lost(sorted(gone))
        waiting -= gone
        if waiting and time.monotonic() > self._deadline:
            for proc in sorted(waiting):
                self.event("error", f"{proc} did not finish tick {t} ms within "
                                    f"{self.task_timeout_s:g} s: its tasks are dropped")
                for key in [k for k in self.tasks if k[0] == proc]:
                    del self.tasks[key]
            waiting.clear()
        if not waiting:
            self._tick_complete()

    def _finish(self, t: int) -> None:
        if self.finished.is_set():
            return
        self._tick_t = None
        self._waiting = set()
        self._merge(self.own_counts())
        with self._lock:
            procs = sorted(p for p in self.consumes if p not in self.dead)
            mail = {p: self.mail.pop(p, []) for p in procs}
            messages, self.record_mail = self.record_mail, []
        for proc in procs:      # each process's last inbox
            self._tick_publisher(proc).put(_encode(
                {"t_ms": t, "due": {}, "seq": self.seq, "inbox": mail[proc], "finished": True}))
        self._finished_pub.put(_encode({"t_ms": t, "seq": self.seq, "messages": messages}))
        self.finished.set()
        self._wake.set()

    def _publish_tick(self, t: int, due: dict[str, list[str]]) -> None:
        seq = self.seq
        with self._lock:
            lost = sorted(self.declared_lost)
            mail = {proc: self.mail.pop(proc) for proc in due if proc in self.mail}
        for proc, names in due.items():
            pub = self._tick_publisher(proc)
            msg = {"t_ms": t, "due": {proc: names}, "seq": seq}
            if lost:
                msg["lost"] = lost
            inbox = mail.get(proc)
            if inbox:
                msg["inbox"] = inbox
            if self.images:
                results = {}
                for name in names:
                    ops = self.images.get((proc, name))
                    if ops is not None:
                        r = self.image.run(proc, ops)
                        if r is not None:
                            results[name] = r
                if results:
                    msg["image"] = results
            pub.put(_encode(msg))
        if t >= self._next_mark:
            with self._lock:
                messages, self.record_mail = self.record_mail, []
            mark = {"t_ms": t, "due": due, "seq": seq}
            if messages:
                mark["messages"] = messages
            self._tick_pub.put(_encode(mark))
            self._next_mark = t + self.mark_ms

    def _tick_publisher(self, proc: str):
        pub = self._proc_pubs.get(proc)
        if pub is None:
            pub = self._proc_pubs[proc] = self.session.declare_publisher(
                tick_key(self.layout, proc), **qos("realtime", json=True))
        return pub

    def close(self) -> None:
        for e in (self._done_sub, self._reg, self._alive, self._tick_pub, self._finished_pub,
                  *self._proc_pubs.values()):
            undeclare(e)


class ClockParticipant:
    """A process's side of lockstep: runs its tasks on the master's ticks.

    :param counts: the process's counted streams now ({key: count}).
    :param on_time: called with t before the tasks of a tick run (the
        process's time stamp).
    :param deliver: ``deliver(announced)`` hands the consumed messages this
        tick may see to the process (held back until then: a message sent
        in tick t is seen from the next tick on, never during tick t).
    :param on_lost: ``on_lost(process)`` at the first tick that names a
        process as lost, before the tick's tasks run.
    """

    def __init__(self, session, layout: Layout, process: str, tracker: SeqTracker,
                 counts: Callable[[], dict], on_time: Callable[[int], None],
                 input_timeout_s: float = 30.0, event: Callable[..., None] | None = None,
                 deliver: Callable[[dict], None] | None = None,
                 on_lost: Callable[[str], None] | None = None, image=None,
                 relay=None) -> None:
        self.session = session
        self.image = image        # a ProcessImage (hil_interface.process_image) or None
        self.relay = relay        # the Node: relayed inbox in, relayed outbox out
        self._registered = False
        self.deliver = deliver
        self.on_lost = on_lost
        self.lost: set[str] = set()
        self.layout = layout
        self.process = process
        self.tracker = tracker
        self.counts = counts
        self.on_time = on_time
        self.input_timeout_s = float(input_timeout_s)
        self.event = event or (lambda *a, **k: None)
        self.tasks: dict[str, Task] = {}
        self._lock = threading.Lock()
        self._done_pub = session.declare_publisher(layout.done, **qos("realtime", json=True))
        # the ticks wait in Zenoh's own channel for the task thread's recv (no
        # Python callback in a Zenoh thread, no hand-over); this process's
        # own wake-ups (stop, the broadcast finish) go in the same channel
        key = tick_key(layout, process)
        self._tick_sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(256))
        self._local = session.declare_publisher(key, allowed_destination=zenoh.Locality.SESSION_LOCAL)
        self._fin_sub = session.declare_subscriber(layout.finished, self._on_finished)
        self.finished = threading.Event()
        self._stop = threading.Event()
        self.t_ms = 0

    def _note_lost(self, lost) -> None:
        if not lost and not self.lost:      # the common case: nobody lost
            return
        lost = set(lost)
        for proc in sorted(lost - self.lost):
            if self.on_lost is not None:
                self.on_lost(proc)
        self.lost = lost          # a process back (a new token) is dropped from the list

    def _on_finished(self, sample) -> None:
        if self.relay is not None and self._registered:
            return      # its last inbox comes on its own key ("finished": true)
        self._local.put(b"F" + sample.payload.to_bytes())

    def _finish(self, msg: Finished | Tick) -> None:
        """The last tick ran: hand over everything announced - the last
        relayed inbox (a ``finished`` tick) and the awaited streams (an upload
        area gets the state of the last cycles too)."""
        self.t_ms = msg.t_ms
        self.on_time(self.t_ms)
        inbox = getattr(msg, "inbox", None)
        if self.relay is not None and inbox:
            self.relay.take_relayed(inbox)
        announced = msg.seq
        self.tracker.wait(announced, min(self.input_timeout_s, 5.0))
        if self.deliver is not None:
            self.deliver(announced)
        self.finished.set()

    def _register(self, message: dict, timeout_s: float = 60.0) -> dict:
        """Send a registration, retrying until the master answers."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                r = request(self.session, self.layout.register, message, timeout_s=1.0)
            except RequestFailed:
                if time.monotonic() > deadline or self._stop.is_set():
                    raise
                time.sleep(0.05)
                continue
            answer = convert(r, RegisterReply)
            if not answer.ok:
                raise RequestFailed(f"lockstep registration refused: {answer.error}")
            if message.get("op") == "add":
                self._registered = True
            return r

    def add(self, task: Task) -> None:
        with self._lock:
            self.tasks[task.name] = task
        self._register({"op": "add", "process": self.process, "task": task.name,
                        "period_ms": task.period_ms, "phase_ms": task.phase_ms,
                        "seq": self.counts(),
                        "consumes": [] if self.relay is None else self.relay.relayed_keys()})

    def confirm_outputs(self, outputs) -> list:
        """Ask the master which of ``outputs`` ([addr, width]) take batched
        writes; the process image gets the answer."""
        r = self._register({"op": "outputs", "process": self.process,
                            "outputs": [list(o) for o in outputs]})
        confirmed = convert(r, RegisterReply).outputs
        if self.image is not None:
            self.image.set_outputs(confirmed)
        return confirmed

    def remove(self, name: str) -> Task | None:
        with self._lock:
            task = self.tasks.pop(name, None)
        self._register({"op": "remove", "process": self.process, "task": name,
                        "seq": self.counts()})
        return task

    def stop(self) -> None:
        if not self._stop.is_set():
            self._stop.set()
            try:
                self._local.put(b"S")       # wakes the task thread's recv
            except Exception as exc:  # noqa: BLE001 - zenoh's own error types; the session is closing
                _log.debug("stop: no wake-up sent (%s: %s)", type(exc).__name__, exc)

    def run(self) -> None:
        """Serve ticks until :meth:`stop`."""
        recv = self._tick_sub.recv
        while not self._stop.is_set():
            raw = recv().payload.to_bytes()
            if raw == b"S":
                continue
            try:
                if raw[:1] == b"F":
                    self._finish(parse(raw[1:], Finished))
                    continue
                msg = parse(raw, Tick)
            except MessageRefused as exc:      # refused; the next good tick goes on
                _log.warning("%s", exc)
                self.event("error", str(exc))
                continue
            if msg.finished:
                self._finish_relayed(msg)
                continue
            names = msg.due.get(self.process)
            if names is None:
                continue
            t = msg.t_ms
            self.t_ms = t
            short = self.tracker.wait(msg.seq, self.input_timeout_s)
            if short:
                self.event("error", f"tick {t} ms: inputs missing after "
                                    f"{self.input_timeout_s:g} s: {short}")
            self.on_time(t)
            relay = self.relay
            if relay is not None and msg.inbox:
                relay.take_relayed(msg.inbox)
            if self.deliver is not None:
                self.deliver(msg.seq)
            self._note_lost(msg.lost)
            with self._lock:
                due = [self.tasks[n] for n in names if n in self.tasks]
            image = self.image
            if image is None:
                for task in due:
                    task.run(t)
            else:
                image.begin_tick(msg.image)
                for task in due:
                    image.enter(task.name)
                    task.run(t)
                writes, declared = image.end_tick()
            done = {"t_ms": t, "process": self.process, "seq": self.counts()}
            if image is not None:
                if writes:
                    done["writes"] = writes
                if declared:
                    done["image"] = declared
            if relay is not None:
                data = relay.drain_outbox()
                if data:
                    done["data"] = _raw(data)
            self._done_pub.put(_encode(done))

    def _finish_relayed(self, msg: Tick) -> None:
        """The run finished: the last inbox, then what the finish hands over;
        anything relayed published since goes in a final done."""
        self._finish(msg)
        data = [] if self.relay is None else self.relay.drain_outbox()
        if data:
            self._done_pub.put(_encode({"t_ms": msg.t_ms, "process": self.process, "final": True,
                                        "data": _raw(data)}))

    def close(self) -> None:
        self.stop()
        for e in (self._fin_sub, self._done_pub, self._local, self._tick_sub):
            undeclare(e)
