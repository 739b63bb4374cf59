"""The register protocol on every transport. One contract class runs on the
python-can virtual bus (lockstep and threaded) and on the Zenoh CAN bus; the
results must equal direct calls on a twin emulator (same seed)."""

from __future__ import annotations

import time

import can
import pytest

from hil_interface import addresses as A
from hil_interface import protocol as P
from hil_interface.client import RegisterClient
from hil_interface.registers import (WRITTEN, BusError, BusErrorCode, RegisterRead,
                                     RegisterResult, RegisterWrite)
from io_emulator.hardware import HardwareEmulator
from io_emulator.server import CanRegisterServer
from hil_interface.transports.can_bus import CanTransport
from hil_interface.transports.inprocess import InProcessTransport
from station.virtual_link import VirtualCanLink
from hil_interface.transports.zenoh_can import ZenohCanBus
from v15base.errors import UserError

R, W = RegisterRead, RegisterWrite
CYCLE = ([R(A.ENCODER[i], 16) for i in range(3)] + [R(A.STATUS_CARD0, 8)]
         + [W(A.SERVO_DRIVER[i], 16, v) for i, v in enumerate((120, -80, 40))]
         + [W(A.WATCHDOG_CARD0, 8, 0xFF)])
MIXED = [R(A.STATUS_CARD0, 8), W(A.SERVO_ENABLE_CARD0, 8, 1), R(A.HOME_LATCH_CARD0, 8),
         R(A.ENCODER[0] + 1, 16), W(A.HOME_LATCH_CARD0, 8, 0x0F), R(0x1000, 16),
         W(A.RTI600_BASE, 16, 8), R(A.RTI600_BASE, 16), R(A.RTI600_BASE, 16),
         R(A.HOME_STATUS_CARD0, 8), W(A.SERVO_DRIVER[0], 16, -1)]


def comparable(results):
    """Bus errors compared by address and code: the reason's words stay on the
    emulator's side; the protocol carries the code."""
    return [("error", r.error.addr, r.error.code) if r.error is not None else r.value
            for r in results]


def values(*vs):
    """The results of accesses that succeeded with these values (None: a write)."""
    return [RegisterResult(v) for v in vs]


class Link:
    """What a contract test needs: an emulator, a client, the raw client bus."""

    def __init__(self, emulator, client, bus, server, pump=None, close=()):
        self.emulator, self.client, self.bus, self.pump = emulator, client, bus, pump
        self.server = server
        self._close = close

    def responses(self, n=1, timeout=2.0):
        """Raw frames received on the client bus."""
        out, deadline = [], time.monotonic() + timeout
        while len(out) < n and time.monotonic() < deadline:
            if self.pump:
                self.pump()
            msg = self.bus.recv(0.0 if self.pump else 0.05)
            if msg is not None:
                out.append(msg)
        return out

    def close(self):
        for f in self._close:
            f()


class RegisterBusContract:
    """Subclasses provide ``make_link(emulator)``."""

    @pytest.fixture
    def link(self, endpoint):
        self.endpoint = endpoint
        emu = HardwareEmulator(seed=11)
        link = self.make_link(emu)
        try:
            yield link
        finally:
            link.close()
            emu.close()

    @pytest.fixture
    def twin(self):
        with HardwareEmulator(seed=11) as emu:
            yield RegisterClient(InProcessTransport(emu))

    def test_results_equal_direct_calls(self, link, twin):
        for ops in (CYCLE, MIXED, CYCLE):
            got = link.client.transact(ops)
            assert comparable(got) == comparable(twin.transact(ops))
            link.emulator.advance(10)
            twin.transport.emulator.advance(10)
        assert isinstance(got[0].value, int) and got[0].ok

    def test_bus_errors_carry_their_code(self, link):
        errors = [r.error for r in link.client.transact(MIXED)]
        assert errors[2].code == BusErrorCode.DIRECTION
        assert errors[3].code == BusErrorCode.MISALIGNED
        assert errors[4].code == BusErrorCode.VALUE
        assert errors[5].code == BusErrorCode.UNMAPPED
        assert errors[2].addr == A.HOME_LATCH_CARD0
        assert not any(e.timed_out for e in errors[2:6])
        with pytest.raises(BusError):
            link.client.read(A.HOME_LATCH_CARD0, 8)

    def test_many_pipelined_transactions_in_order(self, link):
        link.client.write(A.ENCODER[0], 16, 1000)
        ops = [R(A.ENCODER[0], 16), W(A.ENCODER[0], 16, 2000)] * 40
        results = link.client.transact(ops)
        assert results == values(1000, None) + values(2000, None) * 39
        assert link.client.stats.timeouts == 0

    def test_tags_wrap_around(self, link):
        link.client.transport._tag = P.TAG_MAX - 2
        assert link.client.transact([R(A.STATUS_CARD0, 8)] * 6) == values(A.STATUS_WATCHDOG) * 6

    def test_malformed_frames_get_an_error_response_and_change_nothing(self, link):
        before = link.client.transact(CYCLE[:4])
        bad = [bytes(6), bytes([0x32, 0, 0xFC, 0, 0x80, 0, 5, 0]),
               bytes([0x22, 0, 0xFC, 0, 0x80, 0, 5, 9])]
        for i, data in enumerate(bad):
            link.bus.send(can.Message(arbitration_id=P.request_id(1, 500 + i), data=data,
                                      is_extended_id=True, check=False))
        got = link.responses(len(bad))
        assert sorted(m.arbitration_id & 0xFFFF for m in got) == [500, 501, 502]
        for m in got:
            r = P.decode_response(m.arbitration_id, m.data)
            assert r.status == P.STATUS_ERROR and r.error == BusErrorCode.MALFORMED
        assert link.client.transact(CYCLE[:4]) == before
        assert link.client.read(A.SERVO_DRIVER[0], 16) == 0

    def test_other_traffic_is_ignored(self, link):
        for arb, ext in ((0x123, False), (0x0B010000, True), (P.request_id(9, 1), True),
                         (P.response_id(1, 1), True)):
            link.bus.send(can.Message(arbitration_id=arb, is_extended_id=ext, data=bytes(8)))
        assert link.responses(1, timeout=0.2) == []
        assert link.client.read(A.STATUS_CARD0, 8) == A.STATUS_WATCHDOG

    def test_a_lost_frame_is_a_counted_timeout_not_a_hang(self, link):
        link.emulator.apply_faults([{"kind": "can_drop", "every": 3}])
        ops = [W(A.SERVO_DRIVER[0], 16, k) for k in range(1, 7)]
        t0 = time.monotonic()
        results = link.client.transact(ops)
        assert time.monotonic() - t0 < 2.0
        lost = [i for i, r in enumerate(results) if r.error is not None and r.error.timed_out]
        assert lost == [2, 5]
        assert results[2].error == BusError(A.SERVO_DRIVER[0], "no response (timeout)",
                                            BusErrorCode.TIMEOUT)
        assert all(r is WRITTEN for i, r in enumerate(results) if i not in lost)
        assert link.client.stats.timeouts == 2
        assert link.emulator.read(A.SERVO_DRIVER[0], 16) == 5  # write 6 was lost, 3 as well

    def test_delayed_responses_time_out_and_arrive_stale(self, link):
        link.emulator.apply_faults([{"kind": "can_delay", "delay_ms": 5, "duration_ms": 5}])
        r = link.client.transact([R(A.STATUS_CARD0, 8)])
        assert r[0].error.timed_out and r[0].value is None
        link.emulator.advance(5)
        self.release(link)
        assert link.client.read(A.STATUS_CARD0, 8) == A.STATUS_WATCHDOG  # late reply discarded
        assert link.client.transport.stats.stale == 1

    def release(self, link):
        """Let the server send the responses that became due, and let them arrive."""
        if link.pump is None:
            deadline = time.monotonic() + 5
            while link.server._held and time.monotonic() < deadline:
                time.sleep(0.005)
            time.sleep(0.1)  # in flight on the bus


class TestVirtualLockstep(RegisterBusContract):
    def make_link(self, emu):
        v = VirtualCanLink(emu, lockstep=True)
        return Link(emu, v.client, v.client_bus, v.server, pump=v.server.serve_pending,
                    close=[v.close])


class TestVirtualThreaded(RegisterBusContract):
    def make_link(self, emu):
        v = VirtualCanLink(emu, lockstep=False, timeout_s=0.2)
        return Link(emu, v.client, v.client_bus, v.server, close=[v.close])


class TestZenoh(RegisterBusContract):
    def make_link(self, emu):
        server_bus = can.Bus(interface="zenoh", channel="test/can", listen=[self.endpoint])
        client_bus = ZenohCanBus(channel="test/can", connect=[self.endpoint], wait_for_peer_s=5)
        server = CanRegisterServer(emu, server_bus).start()
        client = RegisterClient(CanTransport(client_bus, timeout_s=0.3))
        client.wait_ready(5)
        return Link(emu, client, client_bus, server,
                    close=[server.stop, client_bus.shutdown, server_bus.shutdown])


def test_inprocess_transport_runs_ops_directly(hw):
    client = RegisterClient(InProcessTransport(hw))
    assert client.transact([W(A.WATCHDOG_CARD0, 8, 0xFF), R(A.STATUS_CARD0, 8)]) == values(None, 0)


@pytest.mark.parametrize("op", [("r", 1, 8), ["w", 0, 8, 1], None, A.STATUS_CARD0])
def test_what_is_not_an_op_is_refused_before_anything_is_sent(hw, op):
    client = RegisterClient(InProcessTransport(hw))
    with pytest.raises(UserError, match="op #2 .*: expected a RegisterRead or RegisterWrite"):
        client.transact([W(A.SERVO_DRIVER[0], 16, 5), op])
    assert hw.read(A.SERVO_DRIVER[0], 16) == 0


@pytest.mark.parametrize("make,why", [(lambda: R(-1, 8), "address"), (lambda: R(0, 32), "width"),
                                      (lambda: R(True, 8), "address"),
                                      (lambda: R(0x00FC0000, 16.0), "width"),
                                      (lambda: W(0, 8, 300), "value"), (lambda: W(0, 8, 1.0), "value"),
                                      (lambda: W(0, 8, True), "value"),
                                      (lambda: W(0, 16, -32769), "-32768..65535")])
def test_malformed_ops_cannot_be_made(make, why):
    with pytest.raises(UserError, match=why):
        make()
