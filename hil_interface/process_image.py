"""The per-cycle process image of a lockstep run, as PLCs and EtherCAT
masters exchange process data: the register accesses a CPU's periodic task
makes every cycle travel with the clock's tick and the task's ``done``
instead of as CAN round trips (docs/can_protocol.md, "The process image").

- **Inputs.** A task declares the transaction its next tick starts with (the
  same op list, reads and writes in their order: CPU_2's status reads, the
  watchdog reloads, the input latch strobe, the input and encoder reads).
  The hardware runs that transaction, op by op with the register protocol's
  exact semantics, when it publishes the tick, and the tick carries the
  results. The task's first exchange of the tick, if it is that transaction,
  is answered from them; a task declares again after every tick (``None``:
  its next tick makes no declared transaction - e.g. CPU_2's first cycle
  initialises the cards first - and it goes through the register protocol).
- **Outputs.** Writes the task makes after its image, to registers the
  hardware confirmed cannot refuse a value (mapped, writable, of that width,
  not checking values: the servo drivers, relays, latches, binary outputs),
  are batched and go back with the task's ``done``; the hardware applies them
  in order before its clock moves on. Their results are known before they
  are applied: such a write always succeeds.
- **Everything else** goes through the register protocol as before: an
  exchange that is not the declared one, a write to another register, a
  write before the image, any exchange from another thread (a device
  request), and every exchange of a tick without an image - the hardware
  sends none while a ``can_drop`` or ``can_delay`` fault is active (or
  delayed responses are still held), so CAN faults act on every access.

Wire form (JSON, in the tick and done messages of runtime.lockstep_clock):
an op is ``[addr, width]`` (a read) or ``[addr, width, value]`` (a write,
the value masked to its width as the CAN request carries it); a result is
the value read (an integer >= 0), ``null`` (a write done) or ``-code`` (a
bus error with that :class:`~hil_interface.registers.BusErrorCode`, built as
the CAN client builds it: :meth:`BusError.from_code`).

>>> ops = [RegisterRead(0x00FC0301, 8), RegisterWrite(0x00FC0303, 8, -1)]
>>> encode_ops(ops)
[[16515841, 8], [16515843, 8, 255]]
>>> decode_ops(encode_ops(ops)) == [RegisterRead(0x00FC0301, 8), RegisterWrite(0x00FC0303, 8, 255)]
True
>>> [r.value for r in decode_results([8, None], ops)], decode_results([-1], ops[:1])[0].error.code
([8, None], <BusErrorCode.UNMAPPED: 1>)
"""

from __future__ import annotations

import threading
from typing import Callable, Sequence

from hil_interface.registers import (WRITTEN, BusError, RegisterOp, RegisterRead, RegisterResult,
                                     RegisterWrite)
from v15base import log

__all__ = ["ImageStats", "ProcessImage", "decode_ops", "decode_results", "encode_ops",
           "encode_results"]

_log = log.logger("interface.image")


def encode_ops(ops: Sequence[RegisterOp]) -> list[list[int]]:
    out = []
    for op in ops:
        if op.__class__ is RegisterRead:
            out.append([op.addr, op.width])
        else:
            out.append([op.addr, op.width, op.value & ((1 << op.width) - 1)])
    return out


def decode_ops(items) -> list[RegisterOp]:
    """The ops of their wire form; ValueError naming the first bad one."""
    ops: list[RegisterOp] = []
    for i, item in enumerate(items):
        if not isinstance(item, (list, tuple)) or len(item) not in (2, 3) or not all(
                isinstance(x, int) and not isinstance(x, bool) for x in item):
            raise ValueError(f"op #{i + 1} {item!r}: expected [addr, width] or "
                             "[addr, width, value] (integers)")
        ops.append(RegisterRead(item[0], item[1]) if len(item) == 2
                   else RegisterWrite(item[0], item[1], item[2]))
    return ops


def encode_results(results: Sequence[RegisterResult]) -> list:
    out: list = []
    for r in results:
        if r.error is not None:
            out.append(-int(r.error.code))
        else:
            out.append(r.value)
    return out


def decode_results(items, ops: Sequence[RegisterOp]) -> list[RegisterResult]:
    out = []
    for item, op in zip(items, ops):
        if item is None:
            out.append(WRITTEN)
        elif item < 0:
            out.append(RegisterResult(error=BusError.from_code(op.addr, -item)))
        else:
            out.append(RegisterResult(item))
    return out


class ImageStats:
    __slots__ = ("images", "batched", "fallback", "mismatched", "flushed")

    def __init__(self) -> None:
        self.images = 0       # exchanges answered from the tick's image
        self.batched = 0      # writes sent with the done
        self.fallback = 0     # exchanges of the tick thread over the register protocol
        self.mismatched = 0   # images not used as declared (their ops ran anyway: logged)
        self.flushed = 0      # batched writes sent ahead of a later exchange of the same tick

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__}


class ProcessImage:
    """A transport (for a :class:`~hil_interface.client.RegisterClient`) that
    answers a task's declared transaction from the tick's image and batches
    its certain writes, and hands every other exchange to ``inner`` (the
    CAN transport) unchanged.

    The lockstep participant drives it: :meth:`begin_tick` with the tick's
    results before the tasks, :meth:`enter` before each task,
    :meth:`end_tick` after them (the writes and the new declarations for the
    done)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.stats = ImageStats()
        self._declared: dict[str, Callable[[], Sequence[RegisterOp] | None]] = {}
        self._sent: dict[str, tuple | None] = {}      # task -> the ops last declared
        self.candidates: list[tuple[int, int]] = []   # (addr, width) the process would batch
        self._outputs: frozenset = frozenset()        # those the hardware confirmed
        self._pending: dict[str, list] = {}           # task -> encoded results of this tick
        self._task: str | None = None
        self._image_ops: tuple | None = None          # the current task's unused image
        self._image_results: list | None = None
        self._batching = False                        # the current task used its image
        self._batch: list[RegisterWrite] = []
        self._thread: int | None = None
        self._lock = threading.Lock()

    # ---- what the process declares ----

    def declare(self, task: str, first_transaction: Callable[[], Sequence[RegisterOp] | None]
                ) -> None:
        """``task``'s input image: ``first_transaction()`` is asked after each of
        its ticks for the op list its next tick starts with (None: none)."""
        with self._lock:
            self._declared[task] = first_transaction
            self._sent.setdefault(task, None)

    def undeclare(self, task: str) -> None:
        with self._lock:
            self._declared.pop(task, None)

    def want_outputs(self, registers) -> None:
        """The registers ((addr, width)) the tasks write every cycle after
        their image: the hardware is asked to confirm them before the start."""
        self.candidates = sorted({(int(a), int(w)) for a, w in registers})

    def set_outputs(self, accepted) -> None:
        """The registers the hardware confirmed for batched writes."""
        self._outputs = frozenset((int(a), int(w)) for a, w in accepted)

    @property
    def outputs(self) -> frozenset:
        return self._outputs

    # ---- the participant's side ----

    def begin_tick(self, image: dict | None) -> None:
        self._pending = dict(image or {})
        self._thread = threading.get_ident()

    def enter(self, task: str) -> None:
        """The task ``task`` runs now (in the tick thread)."""
        self._close_task()
        self._task = task
        results = self._pending.pop(task, None)
        ops = self._sent.get(task)
        if results is not None and ops is not None and len(results) == len(ops):
            self._image_ops, self._image_results = ops, results
        elif results is not None:
            self._mismatch(task, "its image does not fit the declared transaction")

    def end_tick(self) -> tuple[list, dict]:
        """(the batched writes, encoded; the declarations that changed:
        ``{task: encoded ops or None}``) for the done."""
        self._close_task()
        for task in list(self._pending):
            self._pending.pop(task)
            self._mismatch(task, "the task did not run")
        self._thread = None
        writes = encode_ops(self._batch) if self._batch else []
        self.stats.batched += len(self._batch)
        self._batch = []
        changed = {}
        with self._lock:
            declared = list(self._declared.items())
            for task in [t for t in self._sent if t not in self._declared]:
                del self._sent[task]
                changed[task] = None
        for task, fn in declared:
            ops = fn()
            ops = None if ops is None else tuple(ops)
            if ops != self._sent.get(task):
                self._sent[task] = ops
                changed[task] = None if ops is None else encode_ops(ops)
        return writes, changed

    def _close_task(self) -> None:
        if self._image_ops is not None:
            self._mismatch(self._task, "the task made no exchange")
        self._image_ops = self._image_results = None
        self._batching = False
        self._task = None

    def _mismatch(self, task, why: str) -> None:
        # the hardware ran the declared ops at the tick's time: as if the task
        # had made its transaction and not looked at the results
        self.stats.mismatched += 1
        _log.warning("process image of %s not used (%s); its transaction ran at the tick",
                     task, why)

    # ---- the transport ----

    def exchange(self, ops: Sequence[RegisterOp]) -> list[RegisterResult]:
        if threading.get_ident() != self._thread:
            return self.inner.exchange(ops)
        image = self._image_ops
        if image is not None:
            self._image_ops = None
            if len(ops) == len(image) and tuple(ops) == image:
                results = decode_results(self._image_results, ops)
                self._image_results = None
                self.stats.images += 1
                self._batching = True
                return results
            self._image_results = None
            self._mismatch(self._task, "the first exchange differs from the declared one")
        if self._batching:
            outputs = self._outputs
            if all(op.__class__ is RegisterWrite and (op.addr, op.width) in outputs
                   for op in ops):
                self._batch.extend(ops)
                return [WRITTEN] * len(ops)
        if self._batch:
            self._flush()       # an earlier task's writes of this tick too
        self.stats.fallback += 1
        return self.inner.exchange(ops)

    def _flush(self) -> None:
        """A later exchange of the same tick must see the batched writes done."""
        batch, self._batch = self._batch, []
        if not batch:
            return
        self.stats.flushed += len(batch)
        for op, r in zip(batch, self.inner.exchange(batch)):
            if r.error is not None:
                _log.error("batched write refused when sent ahead: %s", r.error)

    @property
    def timeout_s(self):
        return getattr(self.inner, "timeout_s", None)

    @timeout_s.setter
    def timeout_s(self, value) -> None:
        self.inner.timeout_s = value

    def close(self) -> None:
        close = getattr(self.inner, "close", None)
        if close is not None:
            close()
