"""One contract for both ways a register access reaches the emulated
hardware in a lockstep run: as CAN register frames (the register protocol on
python-can's virtual bus, the server pumped by the client) and through the
per-cycle process image (``CanRegisterServer.run_image`` for a declared
transaction, ``apply_writes`` for writes batched with a done, to the
registers ``confirm_outputs`` accepted).

Every case runs on both paths against its own emulator (same seed); each
asserts what the hardware's manual says (busy bit, watchdog, latch strobe,
bus errors, ...) and the two paths must give the same results - value, or
bus error with the same code and the same text the CAN client builds - and
leave the emulator in the same state. While a CAN fault (``can_drop``,
``can_delay``) acts the hardware offers no image, so the image path falls
back to the frames, as the process image does, and the fault acts on every
access."""

from __future__ import annotations

import pytest

from hil_interface import addresses as A
from hil_interface.process_image import decode_results, encode_ops
from hil_interface.registers import (CODE_TEXT, WRITTEN, BusError, BusErrorCode, RegisterRead,
                                     RegisterWrite)
from io_emulator import rti600
from io_emulator.hardware import HardwareEmulator
from station.virtual_link import VirtualCanLink

R, W = RegisterRead, RegisterWrite
SEED = 7


class CanPath:
    """Every access as CAN register frames."""

    name = "can"

    def __init__(self, emu: HardwareEmulator) -> None:
        self.emu = emu
        self.link = VirtualCanLink(emu, lockstep=True)
        self.server = self.link.server
        self.via: list[str] = []
        self.log: list = []

    def transact(self, ops):
        results = self._transact(list(ops))
        assert len(results) == len(ops)
        self.log.append(seen(results))
        return results

    def _transact(self, ops):
        self.via.append("can")
        return self.link.client.transact(ops)

    def advance(self, ms: int) -> None:
        self.emu.advance(ms)
        self.log.append(("t", self.emu.time_ms))

    def close(self) -> None:
        self.link.close()


class ImagePath(CanPath):
    """Every access through the process image's hardware side: a transaction
    that only writes registers the hardware confirmed for batching goes with
    a done (``apply_writes``; the CPU side answers such writes as done, as
    ProcessImage does), any other runs as a declared transaction
    (``run_image``). No image while CAN faults act: the frames then."""

    name = "image"

    def __init__(self, emu: HardwareEmulator) -> None:
        super().__init__(emu)
        writable = [[r.address, r.width] for r in emu.map.registers if r.direction == "w"]
        self.outputs = {tuple(o) for o in self.server.confirm_outputs(writable)}
        self.refused: list[str] = []

    def _transact(self, ops):
        wire = encode_ops(ops)
        if not self.server.image_blocked() and all(
                isinstance(op, W) and (op.addr, op.width) in self.outputs for op in ops):
            self.via.append("batched")
            self.refused += self.server.apply_writes(wire)
            return [WRITTEN] * len(ops)
        results = self.server.run_image(wire)
        if results is None:
            return super()._transact(ops)
        self.via.append("image")
        return decode_results(results, ops)


def seen(results) -> list:
    """Results as compared: the value (None for a write) or the bus error's
    address, code and text."""
    return [r.value if r.error is None else ("error", r.error.addr, int(r.error.code),
                                             str(r.error)) for r in results]


def values(results) -> list:
    for r in results:
        assert r.error is None, r.error
    return [r.value for r in results]


def error(addr: int, code: BusErrorCode) -> tuple:
    """A bus error as the CAN client builds it from the response's code."""
    return ("error", addr, int(code), f"bus error at 0x{addr:08x}: {CODE_TEXT[code]}")


def state(emu: HardwareEmulator, server) -> dict:
    """What the accesses may have changed."""
    cards = [dict(relays=c.relays_closed, failure=c.interface_failure,
                  expired=c.watchdog.expired, expires_at=c.watchdog.expires_at,
                  drivers=list(c.drivers), home=(c.home.enable, c.home.latched), ad8=c.ad8,
                  powered=c.powered, locked_out=c.locked_out, status=c.status())
             for c in emu.cards]
    fb = emu.force_board
    return {
        "t_ms": emu.time_ms, "cards": cards,
        "encoders": [emu.read(a, 16) for a in A.ENCODER],
        "rti600": (emu.rti600.channel, emu.rti600.data, emu.rti600._busy_left),
        "inputs": dict(emu.inputs.bytes), "outputs": dict(emu.binary_outputs.bytes),
        "force": (fb.converting, fb.held, list(fb.raw), fb.frames),
        "q": emu.plant.outputs().q.tolist(),
        "server": {k: getattr(server.stats, k)
                   for k in ("bus_errors", "device_errors", "dropped", "delayed", "malformed")},
    }


# ---------------------------------------------------------------- the cases
# each takes a path, asserts the hardware's semantics on it, and returns what
# else must be the same on both paths

def rti600_busy_then_data(p):
    p.emu.set_hand_controller([2.5, -4.0, 0.0, 0.0, 0.0, 9.99])
    ch = A.HAND_CONTROLLER[0]
    # select and poll in one transaction: busy (D15, no data) once, then the code
    got = values(p.transact([W(A.RTI600_BASE, 16, ch), R(A.RTI600_BASE, 16),
                             R(A.RTI600_BASE, 16)]))
    assert got == [None, A.RTI600_BUSY, rti600.code(2.5)]
    # select in one transaction, read in the next at the same virtual time: busy
    p.transact([W(A.RTI600_BASE, 16, A.HAND_CONTROLLER[1])])
    assert values(p.transact([R(A.RTI600_BASE, 16)])) == [A.RTI600_BUSY]
    assert values(p.transact([R(A.RTI600_BASE, 16)])) == [rti600.code(-4.0)]
    # virtual time moved on since the select: no busy read, the held code
    p.transact([W(A.RTI600_BASE, 16, A.HAND_CONTROLLER[5])])
    p.advance(1)
    p.emu.set_hand_controller([0.0] * 6)          # held at the select
    assert values(p.transact([R(A.RTI600_BASE, 16)])) == [rti600.code(9.99)]
    # a channel that does not exist is refused, the last conversion stays
    bad = p.transact([W(A.RTI600_BASE, 16, A.RTI600_CHANNELS), R(A.RTI600_BASE, 16)])
    assert seen(bad) == [error(A.RTI600_BASE, BusErrorCode.VALUE), rti600.code(9.99)]
    # the wired signals: current monitor and tachometer of joint 1 at rest
    got = values(p.transact([W(A.RTI600_BASE, 16, A.TACHOMETER[0]), R(A.RTI600_BASE, 16),
                             R(A.RTI600_BASE, 16)]))
    assert got[1] == A.RTI600_BUSY and got[2] & ~A.RTI600_DATA_MASK == 0
    return p.emu.rti600.channel


def watchdog_reload_on_write(p):
    emu = p.emu
    # power-up: the count-down stands at zero
    assert values(p.transact([R(A.STATUS_CARD0, 8)])) == [A.STATUS_WATCHDOG]
    assert values(p.transact([W(A.WATCHDOG_CARD0, 8, A.WATCHDOG_FULL), R(A.STATUS_CARD0, 8),
                              W(A.SERVO_ENABLE_CARD0, 8, 1)])) == [None, 0, None]
    assert emu.servo_powered
    # a reload every 10 ms keeps it (a write alone: batched on the image path)
    for _ in range(10):
        p.advance(10)
        p.transact([W(A.WATCHDOG_CARD0, 8, A.WATCHDOG_FULL)])
        assert values(p.transact([R(A.STATUS_CARD0, 8)])) == [0]
    assert emu.servo_powered
    # no reload: 0xff allows 20 ms of virtual time
    p.advance(19)
    assert values(p.transact([R(A.STATUS_CARD0, 8)])) == [0] and emu.servo_powered
    p.advance(1)
    assert values(p.transact([R(A.STATUS_CARD0, 8)])) == [A.STATUS_WATCHDOG]
    assert not emu.servo_powered and not emu.cards[0].relays_closed
    # a reload clears bit 3, the relays stay open until written again
    p.transact([W(A.WATCHDOG_CARD0, 8, A.WATCHDOG_FULL)])
    assert values(p.transact([R(A.STATUS_CARD0, 8)])) == [0] and not emu.servo_powered
    # a short reload value: 0x40 allows 6 ms; card 1's watchdog is its own
    p.transact([W(A.WATCHDOG_CARD0, 8, 0x40), W(A.WATCHDOG_CARD1, 8, A.WATCHDOG_FULL)])
    p.advance(5)
    assert values(p.transact([R(A.STATUS_CARD0, 8), R(A.STATUS_CARD1, 8)])) == [0, 0]
    p.advance(1)
    assert values(p.transact([R(A.STATUS_CARD0, 8), R(A.STATUS_CARD1, 8)])) == [
        A.STATUS_WATCHDOG, 0]


def binary_input_latch_strobe(p):
    emu = p.emu
    byte0 = A.BINARY_INPUTS[0]
    bit = 1 << 5                                     # program_start
    emu.set_input("program_start", True)
    assert values(p.transact([R(byte0, 8)])) == [0]  # not latched yet
    p.transact([W(A.BINARY_INPUT_LATCH_CARD0, 8, 1)])
    assert values(p.transact([R(byte0, 8)])) == [0]  # only a written 0 strobes
    # the strobe and the read in one transaction (as the control cycle makes it)
    assert values(p.transact([W(A.BINARY_INPUT_LATCH_CARD0, 8, 0), R(byte0, 8)])) == [None, bit]
    emu.set_input("program_start", False)
    p.advance(10)
    assert values(p.transact([R(byte0, 8)])) == [bit]   # latched, not live
    p.transact([W(A.BINARY_INPUT_LATCH_CARD0, 8, 0)])
    assert values(p.transact([R(byte0, 8)])) == [0]
    # card 1's strobe latches card 1's bytes only; a binary_input fault forces a level
    emu.set_input("emergency_stop", True)
    p.transact([W(A.BINARY_INPUT_LATCH_CARD1, 8, 0)])
    assert values(p.transact([R(byte0, 8)])) == [0]
    emu.apply_faults([{"kind": "binary_input", "name": "cycle_enable", "duration_ms": 50}])
    p.transact([W(A.BINARY_INPUT_LATCH_CARD0, 8, 0)])
    got = values(p.transact([R(a, 8) for a in A.BINARY_INPUTS[:4]]))
    assert got == [1, 0, 1, 0]                       # emergency_stop (bit 0), cycle_enable


# (op, code) refused by the hardware, one transaction each, then all in one
REFUSALS = [
    (R(0x00001000, 16), BusErrorCode.UNMAPPED),                 # no device there
    (R(A.RTI600_BASE + 0x10, 16), BusErrorCode.UNMAPPED),        # inside the RTI-600's window
    (W(A.FORCE_BOARD_BASE + 0x40, 16, 1), BusErrorCode.UNMAPPED),
    (R(A.ENCODER[0], 8), BusErrorCode.WIDTH),                    # a word register read as a byte
    (W(A.SERVO_DRIVER[0], 8, 1), BusErrorCode.WIDTH),
    (R(A.SERVO_DRIVER[0] + 1, 8), BusErrorCode.WIDTH),           # the low byte of a word register
    (R(A.ENCODER[0] + 1, 16), BusErrorCode.MISALIGNED),
    (W(A.STATUS_CARD0, 16, 0xFF), BusErrorCode.MISALIGNED),
    (R(A.SERVO_ENABLE_CARD0, 8), BusErrorCode.DIRECTION),        # write-only
    (W(A.HOME_STATUS_CARD0, 8, 1), BusErrorCode.DIRECTION),      # read-only
    (W(A.FORCE_DATA, 16, 0), BusErrorCode.DIRECTION),
    (R(A.BINARY_INPUT_LATCH_CARD1, 8), BusErrorCode.DIRECTION),
    (W(A.RTI600_BASE, 16, 32), BusErrorCode.VALUE),              # no channel 32
    (W(A.HOME_LATCH_CARD0, 8, 0x0F), BusErrorCode.VALUE),        # upper four bits must stay high
]


def bus_errors(p):
    for op, code in REFUSALS:
        assert seen(p.transact([op])) == [error(op.addr, code)], (op, code)
        # the code is the one the register map gives (the reason's words stay there)
        if code is not BusErrorCode.VALUE:
            assert p.emu.map.refusal(op.addr, op.width, "r" if isinstance(op, R) else "w"
                                     ).code is code
    # all in one transaction with good accesses around them: each on its own
    ops = [R(A.STATUS_CARD0, 8)] + [op for op, _ in REFUSALS] + [R(A.HOME_STATUS_CARD0, 8)]
    got = seen(p.transact(ops))
    assert got[1:-1] == [error(op.addr, code) for op, code in REFUSALS]
    assert got[0] == A.STATUS_WATCHDOG and isinstance(got[-1], int)
    assert p.server.stats.bus_errors == 2 * len(REFUSALS)


def a_register_that_raises(p, monkeypatch):
    emu = p.emu

    def broken(*args):
        raise RuntimeError("the device model failed")

    monkeypatch.setattr(emu.rti600, "read", broken)
    monkeypatch.setattr(emu.rti600, "select", broken)
    got = seen(p.transact([R(A.RTI600_BASE, 16), R(A.STATUS_CARD0, 8),
                           W(A.RTI600_BASE, 16, 3)]))
    assert got == [error(A.RTI600_BASE, BusErrorCode.DEVICE), A.STATUS_WATCHDOG,
                   error(A.RTI600_BASE, BusErrorCode.DEVICE)]
    monkeypatch.setattr(emu.force_board, "data", broken)
    got = seen(p.transact([R(A.FORCE_DATA_WORDS[3], 16)]))
    assert got == [error(A.FORCE_DATA_WORDS[3], BusErrorCode.DEVICE)]
    assert p.server.stats.device_errors == 3 and p.server.alive
    # the server serves on
    monkeypatch.undo()
    assert values(p.transact([W(A.RTI600_BASE, 16, 3), R(A.RTI600_BASE, 16)]))[1] == A.RTI600_BUSY


def force_board_handshake(p):
    p.emu.set_tool_force([0.0, 0.0, -40.0])
    p.advance(5)
    p.transact([R(A.AD_START, 16)])
    p.advance(10)
    got = values(p.transact([R(A.RD_START, 16)] + [R(a, 16) for a in A.FORCE_DATA_WORDS]
                            + [R(A.RD_STOP, 16)]))
    raw = got[1:9]
    assert any(raw), "the board converted the tool force"
    # held while the CPU reads: the same frame until RD_Stop
    p.advance(10)
    again = values(p.transact([R(A.RD_START, 16)] + [R(a, 16) for a in A.FORCE_DATA_WORDS]))
    held = values(p.transact([R(a, 16) for a in A.FORCE_DATA_WORDS] + [R(A.RD_STOP, 16),
                                                                       R(A.AD_STOP, 16)]))
    assert held[:8] == again[1:]
    return p.emu.force_board.frames


def servo_drivers_move_the_arm(p):
    p.transact([W(A.WATCHDOG_CARD0, 8, A.WATCHDOG_FULL), W(A.SERVO_ENABLE_CARD0, 8, 1)])
    before = values(p.transact([R(a, 16) for a in A.ENCODER[:3]]))
    for _ in range(5):
        # the writes of a cycle: drivers, relays, watchdog (batched on the image path)
        p.transact([W(A.SERVO_DRIVER[0], 16, 400), W(A.SERVO_DRIVER[1], 16, -300),
                    W(A.SERVO_DRIVER[2], 16, 0), W(A.SERVO_ENABLE_CARD0, 8, 1),
                    W(A.WATCHDOG_CARD0, 8, A.WATCHDOG_FULL)])
        p.advance(10)
    readback = values(p.transact([R(a, 16) for a in A.SERVO_DRIVER[:3]]))
    assert readback == [400, 0x10000 - 300, 0]
    after = values(p.transact([R(a, 16) for a in A.ENCODER[:3]]))
    assert after[0] != before[0] and after[1] != before[1]
    # binary outputs and the home latch enable, written as bytes
    p.transact([W(A.BINARY_OUTPUTS[0], 8, 0x81), W(A.HOME_LATCH_CARD0, 8, 0xF3)])
    assert p.emu.binary_outputs.bytes[A.BINARY_OUTPUTS[0]] == 0x81
    assert p.emu.cards[0].home.enable == 0x03


def control_cycles(p):
    """The transactions of the controller's cycle, as ControlCycle makes them
    (its read transaction is the declared image; its writes are batched)."""
    reads = ([R(A.STATUS_CARD0, 8), R(A.STATUS_CARD1, 8), W(A.WATCHDOG_CARD0, 8, 0xFF),
              W(A.WATCHDOG_CARD1, 8, 0xFF), W(A.BINARY_INPUT_LATCH_CARD0, 8, 0)]
             + [R(a, 8) for a in A.BINARY_INPUTS[:4]] + [R(a, 16) for a in A.ENCODER[:3]])
    p.transact([W(A.WATCHDOG_CARD0, 8, 0xFF), W(A.WATCHDOG_CARD1, 8, 0xFF),
                W(A.SERVO_ENABLE_CARD0, 8, 0), W(A.HOME_LATCH_CARD0, 8, 0xF0)])
    statuses = []
    for k in range(8):
        got = values(p.transact(reads))
        statuses.append(got[:2])
        p.transact([W(A.SERVO_DRIVER[j], 16, 50 * (k - j)) for j in range(3)]
                   + [W(A.SERVO_ENABLE_CARD0, 8, 1), W(A.BINARY_OUTPUTS[0], 8, k)])
        p.advance(10)
    assert statuses == [[0, 0]] * 8 and p.emu.servo_powered


def can_drop_every_second_request(p):
    emu = p.emu
    emu.apply_faults([{"kind": "can_drop", "every": 2, "duration_ms": 20}])
    assert p.server.image_blocked()
    got = seen(p.transact([R(a, 16) for a in A.ENCODER[:4]]))
    lost = [isinstance(g, tuple) and g[2] == int(BusErrorCode.TIMEOUT) for g in got]
    assert lost == [False, True, False, True]
    assert got[1] == ("error", A.ENCODER[1], int(BusErrorCode.TIMEOUT),
                      f"bus error at 0x{A.ENCODER[1]:08x}: {CODE_TEXT[BusErrorCode.TIMEOUT]}")
    # a lost write is not executed: the watchdog stays expired
    got = seen(p.transact([R(A.STATUS_CARD0, 8), W(A.WATCHDOG_CARD0, 8, 0xFF)]))
    assert got[0] == A.STATUS_WATCHDOG and got[1][2] == int(BusErrorCode.TIMEOUT)
    assert values(p.transact([R(A.STATUS_CARD0, 8)])) == [A.STATUS_WATCHDOG]
    p.advance(10)
    got = seen(p.transact([W(A.WATCHDOG_CARD0, 8, 0xFF), R(A.STATUS_CARD0, 8)]))
    assert got[0][2] == int(BusErrorCode.TIMEOUT) and got[1] == A.STATUS_WATCHDOG
    p.advance(10)                                     # the fault ends at 20 ms
    assert not p.server.image_blocked()
    assert values(p.transact([W(A.WATCHDOG_CARD0, 8, 0xFF), R(A.STATUS_CARD0, 8)])) == [None, 0]
    assert p.server.stats.dropped == 4
    if p.name == "image":
        assert p.via == ["can", "can", "can", "can", "image"]


def can_drop_at_random(p):
    p.emu.apply_faults([{"kind": "can_drop", "probability": 0.5, "start_ms": 10,
                         "duration_ms": 30}])
    assert not p.server.image_blocked()
    p.transact([R(a, 16) for a in A.ENCODER[:3]])
    lost = 0
    for _ in range(4):
        p.advance(10)
        got = seen(p.transact([R(A.STATUS_CARD0, 8)] * 8))
        lost += sum(isinstance(g, tuple) for g in got)
    assert p.server.stats.dropped == lost and 0 < lost < 24
    if p.name == "image":
        assert p.via == ["image", "can", "can", "can", "image"]


def can_delay_holds_responses(p):
    emu = p.emu
    emu.apply_faults([{"kind": "can_delay", "delay_ms": 5, "duration_ms": 10}])
    assert p.server.image_blocked()
    # executed now, answered 5 ms later: too late for the lockstep exchange
    got = seen(p.transact([W(A.WATCHDOG_CARD0, 8, 0xFF), R(A.STATUS_CARD0, 8)]))
    assert [g[2] for g in got] == [int(BusErrorCode.TIMEOUT)] * 2
    assert p.server.stats.delayed == 2
    p.advance(10)                    # the fault is over, its responses are still held
    assert not emu.faults.of("can_delay") and p.server.image_blocked()
    # the late responses go out first (stale for the client), then this one
    assert values(p.transact([R(A.STATUS_CARD0, 8)])) == [0]
    assert p.link.transport.stats.stale == 2
    assert not p.server.image_blocked()
    assert values(p.transact([R(A.STATUS_CARD0, 8)])) == [0]
    if p.name == "image":
        assert p.via == ["can", "can", "image"]


CASES = {f.__name__: f for f in (
    rti600_busy_then_data, watchdog_reload_on_write, binary_input_latch_strobe, bus_errors,
    a_register_that_raises, force_board_handshake, servo_drivers_move_the_arm, control_cycles,
    can_drop_every_second_request, can_drop_at_random, can_delay_holds_responses)}


@pytest.mark.parametrize("case", CASES)
def test_register_semantics_are_the_same_over_can_and_the_process_image(case, monkeypatch):
    outcome = {}
    for path_type in (CanPath, ImagePath):
        with HardwareEmulator(seed=SEED) as emu:
            path = path_type(emu)
            try:
                fn = CASES[case]
                extra = (fn(path, monkeypatch) if fn is a_register_that_raises else fn(path))
                if isinstance(path, ImagePath):
                    assert path.refused == [], "a confirmed output refused a batched write"
                outcome[path.name] = {"results": path.log, "extra": extra,
                                      "state": state(emu, path.server)}
            finally:
                monkeypatch.undo()
                path.close()
    assert outcome["image"]["results"] == outcome["can"]["results"]
    assert outcome["image"]["extra"] == outcome["can"]["extra"]
    assert outcome["image"]["state"] == outcome["can"]["state"]


# ---------------------------------------------------------------- the image's own rules

@pytest.mark.parametrize("fault", [
    {"kind": "can_drop", "every": 3, "duration_ms": 30},
    {"kind": "can_drop", "probability": 0.01, "duration_ms": 30},
    {"kind": "can_delay", "delay_ms": 2, "duration_ms": 30},
], ids=["drop-every", "drop-random", "delay"])
def test_no_image_while_a_can_fault_acts(hw, fault):
    with VirtualCanLink(hw) as link:
        server = link.server
        assert not server.image_blocked()
        assert server.run_image([[A.STATUS_CARD0, 8]]) == [A.STATUS_WATCHDOG]
        hw.apply_faults([dict(fault, start_ms=10)])
        assert not server.image_blocked()           # scheduled, not yet active
        hw.advance(10)
        assert server.image_blocked()
        accesses = server.stats.image_accesses
        # nothing of a declared transaction runs: the watchdog stays as it was
        assert server.run_image([[A.WATCHDOG_CARD0, 8, 0xFF], [A.STATUS_CARD0, 8]]) is None
        assert server.stats.image_accesses == accesses and hw.cards[0].watchdog.expired
        hw.advance(30)
        assert not server.image_blocked()
        assert server.run_image([[A.WATCHDOG_CARD0, 8, 0xFF], [A.STATUS_CARD0, 8]]) == [None, 0]


@pytest.mark.parametrize("fault", [
    {"kind": "adc_offset", "channel": 3, "offset_V": 0.5},
    {"kind": "interface_failure", "card": 1},
    {"kind": "encoder_glitch", "joint": 2, "counts": 40},
    {"kind": "binary_input", "name": "air_off"},
], ids=["adc_offset", "interface_failure", "encoder_glitch", "binary_input"])
def test_other_faults_act_through_the_image(hw, fault):
    """Faults of the devices are register semantics: the image sees them as
    the frames do."""
    with VirtualCanLink(hw) as link:
        hw.apply_faults([fault])
        assert not link.server.image_blocked()
        ops = [W(A.RTI600_BASE, 16, 3), R(A.RTI600_BASE, 16), R(A.RTI600_BASE, 16),
               R(A.STATUS_CARD1, 8), R(A.ENCODER[1], 16), W(A.BINARY_INPUT_LATCH_CARD0, 8, 0),
               R(A.BINARY_INPUTS[0], 8)]
        over_can = seen(link.client.transact(ops))
        image = seen(decode_results(link.server.run_image(encode_ops(ops)), ops))
        assert image == over_can


def test_the_hardware_confirms_only_writes_that_cannot_be_refused(hw):
    with VirtualCanLink(hw) as link:
        server = link.server
        asked = ([[a, 16] for a in A.SERVO_DRIVER] + [[A.SERVO_ENABLE_CARD0, 8],
                 [A.SERVO_ENABLE_CARD1, 8], [A.WATCHDOG_CARD0, 8], [A.BINARY_INPUT_LATCH_CARD0, 8]]
                 + [[a, 8] for a in A.BINARY_OUTPUTS])
        refused = [[A.RTI600_BASE, 16],          # checks its value (channels 0-31)
                   [A.HOME_LATCH_CARD0, 8],      # checks its value (upper four bits high)
                   [0x00001000, 16],             # unmapped
                   [A.HOME_STATUS_CARD0, 8],     # read-only
                   [A.FORCE_DATA, 16],           # read-only
                   [A.SERVO_DRIVER[0], 8],       # another width
                   [A.ENCODER[0] + 1, 16]]       # misaligned
        assert server.confirm_outputs(asked + refused) == asked
        assert server.confirm_outputs([]) == []


def test_every_value_of_a_confirmed_output_is_accepted_over_can():
    """What the hardware confirms for batched writes (their results are known
    before they are applied) must accept any value over the frames too."""
    with HardwareEmulator(seed=SEED) as emu, VirtualCanLink(emu) as link:
        writable = [[r.address, r.width] for r in emu.map.registers if r.direction == "w"]
        confirmed = link.server.confirm_outputs(writable)
        assert [A.SERVO_DRIVER[0], 16] in confirmed and [A.RTI600_BASE, 16] not in confirmed
        refused = []
        for addr, width in confirmed:
            vals = (range(256) if width == 8
                    else (0, 1, 31, 32, 0x7FF, 0x800, 0x7FFF, 0x8000, 0xFFFE, 0xFFFF))
            for r, v in zip(link.client.transact([W(addr, width, v) for v in vals]), vals):
                if r.error is not None:
                    refused.append(f"{addr:#010x}/{width} = {v:#x}: {r.error}")
        assert refused == [], f"{len(refused)} refused, first: {refused[:3]}"


def test_a_refused_batched_write_is_reported_and_the_rest_applied(hw):
    with VirtualCanLink(hw) as link:
        errors = link.server.apply_writes([[A.SERVO_DRIVER[0], 16, 7], [A.RTI600_BASE, 16, 99],
                                           [A.SERVO_DRIVER[1], 16, 0xFFFF]])
        assert errors == [str(BusError.from_code(A.RTI600_BASE, BusErrorCode.VALUE))]
        assert hw.cards[0].drivers[:2] == [7, -1]
        assert link.server.stats.bus_errors == 1 and link.server.stats.image_accesses == 3
