"""Fixtures of the I/O emulator tests: a fresh emulator per test, a free
loopback port per test, and a check that no test leaks a CAN bus channel, a
Zenoh session or a server thread."""

from __future__ import annotations

import threading

import can.interfaces.virtual as virtual
import pytest

from io_emulator.hardware import HardwareEmulator
from hil_interface.zenoh_config import free_port, loopback_endpoint


@pytest.fixture
def hw():
    with HardwareEmulator(seed=1) as emu:
        yield emu


@pytest.fixture
def endpoint() -> str:
    return loopback_endpoint(free_port())


def powered(emu: HardwareEmulator) -> HardwareEmulator:
    """Reload the watchdog and close card 0's relays."""
    from hil_interface import addresses as A

    emu.write(A.WATCHDOG_CARD0, 8, 0xFF)
    emu.write(A.SERVO_ENABLE_CARD0, 8, 1)
    return emu


def run_powered(emu: HardwareEmulator, ms: int, period: int = 10) -> None:
    """Advance ``ms`` with the watchdog reloaded every ``period`` ms, as a controller does."""
    from hil_interface import addresses as A

    for _ in range(ms // period):
        emu.write(A.WATCHDOG_CARD0, 8, 0xFF)
        emu.advance(period)


@pytest.fixture(autouse=True)
def no_leaks():
    from hil_interface.transports.zenoh_can import ZenohCanBus

    channels = set(virtual.channels)
    sessions = ZenohCanBus.live()
    yield
    leaked_channels = set(virtual.channels) - channels
    leaked_threads = [t.name for t in threading.enumerate()
                      if t.name.startswith("can-register-server")]
    assert not leaked_channels, f"virtual CAN channels left open: {leaked_channels}"
    assert ZenohCanBus.live() == sessions, "a Zenoh CAN bus (session) was left open"
    assert not leaked_threads, f"server threads left running: {leaked_threads}"
