"""The register server outlives what goes wrong around it. Two threads
receiving on one Zenoh CAN bus never race for its pending frames: in real
time, the hardware's clock drains the bus before a late jump while the
server thread polls it, and that race once raised IndexError in
``_recv_internal``. A request whose register raises gets an error response
(code 8), and the server serves on. A server that dies anyway is a fault the
hardware process reports."""

from __future__ import annotations

import collections
import threading
import time

import can
import pytest

from hil_interface import addresses as A
from hil_interface.client import RegisterClient
from hil_interface.registers import BusError, BusErrorCode
from hil_interface.transports.can_bus import CanTransport
from io_emulator.hardware import HardwareEmulator
from io_emulator.process import HardwareProcess
from io_emulator.server import CanRegisterServer
from station.virtual_link import VirtualCanLink


class _SlowDeque(collections.deque):
    """A deque whose emptiness check takes long enough for another thread
    to take its last frame meanwhile (the window of the race, made wide)."""

    def __bool__(self) -> bool:
        nonempty = len(self) > 0
        time.sleep(0.05)
        return nonempty


def test_two_threads_receiving_on_one_bus_share_its_pending_frames(endpoint):
    rx = can.Bus(interface="zenoh", channel="test/race", listen=[endpoint])
    tx = can.Bus(interface="zenoh", channel="test/race", connect=[endpoint], wait_for_peer_s=5)
    try:
        frames = [can.Message(arbitration_id=0x100 + k, data=[k], is_extended_id=True)
                  for k in range(2)]
        tx.send_many(frames)                 # one sample, two frames
        first = rx.recv(2.0)
        assert first is not None and first.arbitration_id == 0x100
        rx._batch = _SlowDeque(rx._batch)    # the second frame waits there
        got, errors = [], []

        def receive():
            try:
                got.append(rx.recv(0.0))
            except Exception as exc:  # noqa: BLE001 - the failure this test is about
                errors.append(exc)

        threads = [threading.Thread(target=receive) for _ in range(2)]
        for t in threads:
            t.start()
            time.sleep(0.01)
        for t in threads:
            t.join(5.0)
        assert errors == []
        assert sorted((m.arbitration_id for m in got if m is not None)) == [0x101]
        assert got.count(None) == 1
    finally:
        tx.shutdown()
        rx.shutdown()


def _break_register(emu: HardwareEmulator, addr: int, width: int) -> None:
    def broken():
        raise RuntimeError("the device model failed")
    emu.map._readers[(addr, width)] = broken


@pytest.mark.parametrize("lockstep", [True, False], ids=["pumped", "server-thread"])
def test_a_register_that_raises_is_refused_and_the_server_serves_on(lockstep):
    with HardwareEmulator() as emu, VirtualCanLink(emu, lockstep=lockstep,
                                                   timeout_s=1.0) as link:
        _break_register(emu, A.ENCODER[0], 16)
        with pytest.raises(BusError) as err:
            link.client.read(A.ENCODER[0], 16)
        assert err.value.code == BusErrorCode.DEVICE and not err.value.timed_out
        assert link.client.read(A.ENCODER[1], 16) == emu.read(A.ENCODER[1], 16)
        assert link.server.stats.device_errors == 1
        assert link.server.alive


def test_the_zenoh_server_serves_on_after_a_request_raises(endpoint):
    server_bus = can.Bus(interface="zenoh", channel="test/survive", listen=[endpoint])
    client_bus = can.Bus(interface="zenoh", channel="test/survive", connect=[endpoint],
                         wait_for_peer_s=5)
    with HardwareEmulator() as emu:
        server = CanRegisterServer(emu, server_bus).start(direct=True)
        try:
            client = RegisterClient(CanTransport(client_bus, timeout_s=2.0))
            _break_register(emu, A.ENCODER[0], 16)
            for _ in range(3):
                with pytest.raises(BusError, match="device failed"):
                    client.read(A.ENCODER[0], 16)
            assert client.read(A.ENCODER[2], 16) == emu.read(A.ENCODER[2], 16)
            assert server.stats.device_errors == 3 and server.alive
        finally:
            server.stop()
            client_bus.shutdown()
            server_bus.shutdown()


class _Events:
    """The node's event method (what check_servers reports through)."""

    def __init__(self) -> None:
        self.events = []

    def event(self, kind, text, **fields):
        self.events.append((kind, text, fields))


def test_a_dead_register_server_is_a_fault_of_the_hardware_reported_once():
    with HardwareEmulator() as emu, VirtualCanLink(emu, lockstep=False) as link:
        def die(timeout=0.0):
            raise SystemExit("killed")
        link.server.poll = die
        link.server._thread.join(2.0)
        assert not link.server.alive and "SystemExit" in link.server.failure
        hw = HardwareProcess.__new__(HardwareProcess)     # only its server watch
        hw.node, hw.servers, hw._dead_servers = _Events(), {"cpu2": link.server}, set()
        hw.check_servers()
        hw.check_servers()
        assert [(k, f) for k, _, f in hw.node.events] == [("fault", {"server": "cpu2"})]
        assert "register server of cpu2 died" in hw.node.events[0][1]
