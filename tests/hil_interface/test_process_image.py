"""The CPU side of the per-cycle process image (hil_interface.process_image)
over a recording stand-in for the CAN transport: a task's declared first
transaction is answered from the tick's image, every other exchange reaches
the register protocol unchanged, writes to confirmed outputs are batched for
the done (and sent ahead when a later exchange of the tick must see them),
and the wire form round-trips, bus errors included."""

from __future__ import annotations

import threading

import pytest

from hil_interface import addresses as A
from hil_interface.process_image import (ProcessImage, decode_ops, decode_results, encode_ops,
                                         encode_results)
from hil_interface.registers import (CODE_TEXT, WRITTEN, BusError, BusErrorCode, RegisterRead,
                                     RegisterResult, RegisterWrite)

R, W = RegisterRead, RegisterWrite
STATUS_READS = (R(A.STATUS_CARD0, 8), R(A.STATUS_CARD1, 8))
CYCLE_READS = [*STATUS_READS, W(A.WATCHDOG_CARD0, 8, 0xFF), R(A.ENCODER[0], 16)]
DRIVERS = [(A.SERVO_DRIVER[j], 16) for j in range(3)]


class Inner:
    """The register protocol, as the image sees it: every exchange is kept;
    a read answers its address's low byte, a write succeeds."""

    def __init__(self) -> None:
        self.exchanges: list[list] = []
        self.timeout_s = 0.05
        self.closed = False

    def exchange(self, ops):
        self.exchanges.append(list(ops))
        return [WRITTEN if isinstance(op, W) else RegisterResult(op.addr & 0xFF) for op in ops]

    def close(self) -> None:
        self.closed = True

    @property
    def ops(self) -> list:
        return [op for ex in self.exchanges for op in ex]


def image_of(ops, values=None):
    """The tick's encoded results of ``ops``: reads give ``values`` in turn."""
    values = list(values or [])
    return [None if isinstance(op, W) else values.pop(0) for op in ops]


@pytest.fixture
def img():
    return ProcessImage(Inner())


def declared(img, task="cpu2.control", ops=CYCLE_READS, outputs=DRIVERS):
    """``task`` declares ``ops``; the hardware confirmed ``outputs``; the
    declaration went out with a done (end_tick)."""
    img.declare(task, lambda: ops)
    img.want_outputs(outputs)
    img.set_outputs(outputs)
    writes, changed = img.end_tick()
    assert writes == [] and changed == {task: encode_ops(ops)}
    return img


def test_the_declared_transaction_is_answered_from_the_image(img):
    declared(img)
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [0, 8, 0x1234])})
    img.enter("cpu2.control")
    got = img.exchange(list(CYCLE_READS))
    assert [r.value for r in got] == [0, 8, None, 0x1234] and all(r.ok for r in got)
    assert img.inner.exchanges == []
    assert img.stats.as_dict() == {"images": 1, "batched": 0, "fallback": 0, "mismatched": 0,
                                   "flushed": 0}
    # the image answers once: the same ops again are a round trip
    again = img.exchange(list(CYCLE_READS))
    assert img.inner.exchanges == [CYCLE_READS] and again[0].value == A.STATUS_CARD0 & 0xFF
    assert img.stats.fallback == 1
    assert img.end_tick() == ([], {})


def test_a_bus_error_of_the_image_is_the_one_the_can_client_builds(img):
    declared(img)
    img.begin_tick({"cpu2.control": [0, -int(BusErrorCode.UNMAPPED), None,
                                     -int(BusErrorCode.DEVICE)]})
    img.enter("cpu2.control")
    got = img.exchange(list(CYCLE_READS))
    assert got[0].value == 0 and got[2] == WRITTEN
    assert got[1].error == BusError.from_code(A.STATUS_CARD1, 1)
    assert got[1].error.code is BusErrorCode.UNMAPPED and not got[1].error.timed_out
    assert got[3].error == BusError(A.ENCODER[0], CODE_TEXT[BusErrorCode.DEVICE],
                                    BusErrorCode.DEVICE)
    with pytest.raises(BusError, match="bus error at 0x00fc0000: the device failed"):
        got[3].checked()


def test_a_first_exchange_that_is_not_the_declared_one_goes_over_the_protocol(img, caplog):
    declared(img)
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [0, 0, 5])})
    img.enter("cpu2.control")
    other = [R(A.HOME_STATUS_CARD0, 8)]
    got = img.exchange(other)
    assert img.inner.exchanges == [other] and got[0].value == A.HOME_STATUS_CARD0 & 0xFF
    assert img.stats.mismatched == 1 and img.stats.fallback == 1 and img.stats.images == 0
    assert "not used" in caplog.text
    # the image is gone for this tick: the declared ops now travel too
    img.exchange(list(CYCLE_READS))
    assert img.inner.exchanges[-1] == CYCLE_READS and img.stats.images == 0
    # a write to a confirmed output without an image used is not batched
    img.exchange([W(*DRIVERS[0], 7)])
    assert img.inner.exchanges[-1] == [W(*DRIVERS[0], 7)] and img.stats.batched == 0
    assert img.end_tick()[0] == []


def test_same_ops_with_another_value_are_not_the_declared_transaction(img):
    declared(img)
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [0, 0, 5])})
    img.enter("cpu2.control")
    changed = [*STATUS_READS, W(A.WATCHDOG_CARD0, 8, 0x80), R(A.ENCODER[0], 16)]
    img.exchange(changed)
    assert img.inner.exchanges == [changed] and img.stats.mismatched == 1


def test_an_image_that_does_not_fit_the_declaration_is_not_used(img):
    declared(img)
    img.begin_tick({"cpu2.control": [0, 0]})        # two results for four ops
    img.enter("cpu2.control")
    img.exchange(list(CYCLE_READS))
    assert img.inner.exchanges == [CYCLE_READS]
    assert img.stats.mismatched == 1 and img.stats.images == 0


def test_an_image_not_used_is_counted_whether_or_not_the_task_ran(img):
    declared(img)
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [0, 0, 5])})
    img.enter("cpu2.control")            # the task runs but makes no exchange
    img.end_tick()
    assert img.stats.mismatched == 1
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [0, 0, 5])})
    img.end_tick()                       # the task did not run at all
    assert img.stats.mismatched == 2 and img.inner.exchanges == []


def test_without_an_image_every_exchange_goes_over_the_protocol(img):
    declared(img)
    img.begin_tick(None)                 # e.g. a can_drop fault is active
    img.enter("cpu2.control")
    img.exchange(list(CYCLE_READS))
    img.exchange([W(*DRIVERS[0], 1)])
    assert img.inner.exchanges == [CYCLE_READS, [W(*DRIVERS[0], 1)]]
    assert img.stats.fallback == 2 and img.stats.mismatched == 0
    assert img.end_tick() == ([], {})


def test_exchanges_of_another_thread_go_to_the_inner_transport(img):
    declared(img)
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [0, 0, 5])})
    img.enter("cpu2.control")
    got = []
    t = threading.Thread(target=lambda: got.append(img.exchange(list(CYCLE_READS))))
    t.start()
    t.join(5.0)
    # a device request from another thread: the round trip, the image stays
    assert img.inner.exchanges == [CYCLE_READS] and got[0][0].value == A.STATUS_CARD0 & 0xFF
    assert img.stats.images == 0 and img.stats.fallback == 0
    assert img.exchange(list(CYCLE_READS))[3].value == 5 and img.stats.images == 1
    img.end_tick()
    # outside a tick no thread is the tick thread
    img.exchange([R(A.STATUS_CARD0, 8)])
    assert img.inner.exchanges[-1] == [R(A.STATUS_CARD0, 8)] and img.stats.fallback == 0


def test_writes_to_confirmed_outputs_after_the_image_go_with_the_done(img):
    declared(img)
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [0, 0, 5])})
    img.enter("cpu2.control")
    img.exchange(list(CYCLE_READS))
    writes = [W(A.SERVO_DRIVER[0], 16, -1), W(A.SERVO_DRIVER[1], 16, 300),
              W(A.SERVO_DRIVER[2], 16, 0)]
    assert img.exchange(writes) == [WRITTEN] * 3
    assert img.exchange([W(A.SERVO_DRIVER[0], 16, -2)]) == [WRITTEN]
    assert img.inner.exchanges == []
    batch, changed = img.end_tick()
    # in order, each value as the CAN request carries it (masked to its width)
    assert batch == [[A.SERVO_DRIVER[0], 16, 0xFFFF], [A.SERVO_DRIVER[1], 16, 300],
                     [A.SERVO_DRIVER[2], 16, 0], [A.SERVO_DRIVER[0], 16, 0xFFFE]]
    assert changed == {} and img.stats.batched == 4 and img.stats.flushed == 0
    assert img.end_tick() == ([], {})       # sent once


def test_only_outputs_the_hardware_confirmed_are_batched(img):
    img.declare("cpu2.control", lambda: CYCLE_READS)
    img.want_outputs(DRIVERS + [(A.RTI600_BASE, 16)])
    assert img.candidates == sorted(DRIVERS + [(A.RTI600_BASE, 16)])
    img.set_outputs(DRIVERS)                # the hardware refused the value-checked select
    assert img.outputs == frozenset(DRIVERS)
    img.end_tick()
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [0, 0, 5])})
    img.enter("cpu2.control")
    img.exchange(list(CYCLE_READS))
    img.exchange([W(A.SERVO_DRIVER[0], 16, 4)])
    select = [W(A.RTI600_BASE, 16, 3)]
    img.exchange(select)
    assert img.inner.exchanges == [[W(A.SERVO_DRIVER[0], 16, 4)], select]
    # a confirmed register of another width is another register
    img.exchange([W(A.SERVO_DRIVER[0], 8, 1)])
    assert img.inner.exchanges[-1] == [W(A.SERVO_DRIVER[0], 8, 1)]


@pytest.mark.parametrize("later", [
    [W(A.SERVO_ENABLE_CARD0, 8, 1)],                         # a write to another register
    [R(A.SERVO_DRIVER[0], 16)],                               # a read (of the output itself)
    [R(A.STATUS_CARD0, 8)],                                   # any read
    [W(A.SERVO_DRIVER[1], 16, 9), R(A.ENCODER[1], 16)],       # a mixed transaction
], ids=["other-write", "readback", "read", "mixed"])
def test_a_later_exchange_sends_the_batched_writes_ahead(img, later):
    declared(img)
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [0, 0, 5])})
    img.enter("cpu2.control")
    img.exchange(list(CYCLE_READS))
    first = [W(A.SERVO_DRIVER[0], 16, 11), W(A.SERVO_DRIVER[2], 16, 12)]
    img.exchange(first)
    got = img.exchange(later)
    # the writes reached the hardware before the later exchange, in order
    assert img.inner.exchanges == [first, later]
    assert len(got) == len(later) and img.stats.flushed == 2
    # later certain writes of the tick are batched again, after the flushed ones
    img.exchange([W(A.SERVO_DRIVER[1], 16, 13)])
    batch, _ = img.end_tick()
    assert batch == [[A.SERVO_DRIVER[1], 16, 13]]
    assert img.stats.batched == 1 and img.stats.fallback == 1


def test_a_write_before_the_image_is_not_batched(img):
    declared(img)
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [0, 0, 5])})
    img.enter("cpu2.control")
    img.exchange([W(A.SERVO_DRIVER[0], 16, 1)])       # not the declared transaction
    assert img.inner.exchanges == [[W(A.SERVO_DRIVER[0], 16, 1)]]
    assert img.stats.mismatched == 1 and img.end_tick()[0] == []


def test_batched_writes_of_one_task_are_seen_by_the_next_task_of_the_tick(img):
    """Two tasks of one process in one tick: the second task's round trip
    must find the first task's writes done, as it would without the image
    (its exchange is "a later exchange of the same tick")."""
    img.declare("a", lambda: list(STATUS_READS))
    img.set_outputs(DRIVERS)
    img.end_tick()
    img.begin_tick({"a": [0, 0]})
    img.enter("a")
    img.exchange(list(STATUS_READS))
    img.exchange([W(A.SERVO_DRIVER[0], 16, 21)])
    img.enter("b")                      # a task without an image, same tick
    readback = [R(A.SERVO_DRIVER[0], 16)]
    img.exchange(readback)
    assert img.inner.exchanges == [[W(A.SERVO_DRIVER[0], 16, 21)], readback]
    assert img.end_tick()[0] == []


def test_declarations_go_out_only_when_they_change(img):
    ops = {"cpu2.control": CYCLE_READS, "cpu0.force.loop": [R(A.FORCE_DATA, 16)]}
    img.declare("cpu2.control", lambda: ops["cpu2.control"])
    img.declare("cpu0.force.loop", lambda: ops["cpu0.force.loop"])
    assert img.end_tick()[1] == {"cpu2.control": encode_ops(CYCLE_READS),
                                 "cpu0.force.loop": [[A.FORCE_DATA, 16]]}
    assert img.end_tick()[1] == {}
    ops["cpu2.control"] = list(CYCLE_READS)            # equal ops, a new list: no change
    assert img.end_tick()[1] == {}
    homing = CYCLE_READS + [R(A.HOME_STATUS_CARD0, 8)]
    ops["cpu2.control"] = homing
    assert img.end_tick()[1] == {"cpu2.control": encode_ops(homing)}
    ops["cpu2.control"] = None                          # the next tick makes no transaction
    assert img.end_tick()[1] == {"cpu2.control": None}
    assert img.end_tick()[1] == {}
    img.undeclare("cpu0.force.loop")
    assert img.end_tick()[1] == {"cpu0.force.loop": None}
    assert img.end_tick()[1] == {}
    # declared again later: sent again
    img.declare("cpu0.force.loop", lambda: ops["cpu0.force.loop"])
    assert img.end_tick()[1] == {"cpu0.force.loop": [[A.FORCE_DATA, 16]]}


def test_the_image_answers_the_ops_declared_with_the_last_done(img):
    """The tick's image is of what the done declared, not of what the task
    would declare now."""
    ops = {"now": CYCLE_READS}
    img.declare("cpu2.control", lambda: ops["now"])
    img.end_tick()
    ops["now"] = CYCLE_READS + [R(A.HOME_STATUS_CARD0, 8)]   # changed since: sent next done
    img.begin_tick({"cpu2.control": image_of(CYCLE_READS, [1, 2, 3])})
    img.enter("cpu2.control")
    assert [r.value for r in img.exchange(list(CYCLE_READS))] == [1, 2, None, 3]
    assert img.end_tick()[1] == {"cpu2.control": encode_ops(ops["now"])}


def test_the_transport_settings_reach_the_inner_transport(img):
    assert img.timeout_s == 0.05
    img.timeout_s = 0.2
    assert img.inner.timeout_s == 0.2
    img.close()
    assert img.inner.closed


# ---- the wire form ----

def test_ops_round_trip_with_values_as_the_can_request_carries_them():
    ops = [R(A.ENCODER[2], 16), W(A.SERVO_DRIVER[0], 16, -300), W(A.SERVO_DRIVER[1], 16, 0xFFFF),
           W(A.WATCHDOG_CARD0, 8, 0xFF), W(A.BINARY_INPUT_LATCH_CARD0, 8, -128),
           R(0xFFFFFFFE, 16), W(0, 8, 0)]
    wire = encode_ops(ops)
    assert wire[1] == [A.SERVO_DRIVER[0], 16, 0x10000 - 300] and wire[4][2] == 0x80
    assert all(0 <= item[2] < (1 << item[1]) for item in wire if len(item) == 3)
    back = decode_ops(wire)
    unsigned = [op if isinstance(op, R) else W(op.addr, op.width, op.value & ((1 << op.width) - 1))
                for op in ops]
    assert back == unsigned
    assert encode_ops(back) == wire
    assert decode_ops([tuple(x) for x in wire]) == back


@pytest.mark.parametrize("item", [[1], [1, 8, 0, 0], [1, True], [1.0, 8], "ab", None,
                                  [1, 8, "x"]])
def test_a_bad_wire_op_is_refused_by_its_number(item):
    with pytest.raises(ValueError, match=r"op #2 .*expected \[addr, width\]"):
        decode_ops([[A.STATUS_CARD0, 8], item])


def test_results_round_trip_every_error_code():
    ops = [R(A.ENCODER[0], 16), W(A.SERVO_DRIVER[0], 16, 5), R(A.STATUS_CARD0, 8)]
    for code in BusErrorCode:
        results = [RegisterResult(0xFFFF), WRITTEN,
                   RegisterResult(error=BusError.from_code(A.STATUS_CARD0, int(code)))]
        wire = encode_results(results)
        assert wire == [0xFFFF, None, -int(code)]
        back = decode_results(wire, ops)
        assert back == results
        assert str(back[2].error) == f"bus error at 0x{A.STATUS_CARD0:08x}: {CODE_TEXT[code]}"
        assert back[2].error.timed_out == (code is BusErrorCode.TIMEOUT)
    # a read of value 0 is a value, not an error
    assert decode_results([0], ops[:1]) == [RegisterResult(0)]
    # a code the protocol does not know is malformed, as over CAN
    unknown = decode_results([-99], ops[:1])[0].error
    assert unknown == BusError.from_code(A.ENCODER[0], 99)
    assert unknown.code is BusErrorCode.MALFORMED and "unknown bus error code 99" in str(unknown)
