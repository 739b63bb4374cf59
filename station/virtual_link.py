"""The register protocol over python-can's virtual bus in one process: an
emulator served on a fresh virtual channel, and a client for it.

:class:`VirtualCanLink` wires the emulated hardware to a :class:`RegisterClient`:
lockstep (the client's transport pumps the server - one thread, deterministic)
or threaded (the server runs in its own thread, as in a real-time process).

>>> from io_emulator.hardware import HardwareEmulator
>>> with HardwareEmulator() as hw, VirtualCanLink(hw) as link:
...     link.client.read(0x00FC0301, 8)
8
"""

from __future__ import annotations

import itertools
import os

from hil_interface.client import RegisterClient
from hil_interface.transports.can_bus import CanTransport
from hil_interface.transports.virtual_can import open_virtual_bus
from io_emulator.server import CanRegisterServer

__all__ = ["VirtualCanLink"]

_channels = itertools.count()


class VirtualCanLink:
    """An emulator served on a fresh virtual channel, and a client for it.

    :param lockstep: True: no threads, the client pumps the server; False: the
        server runs in a thread and the client waits up to ``timeout_s``.
    """

    def __init__(self, emulator, channel: str | None = None, node: int = 1,
                 lockstep: bool = True, timeout_s: float = 0.05) -> None:
        self.channel = channel or f"v15-io-{os.getpid()}-{next(_channels)}"
        self.server_bus = open_virtual_bus(self.channel)
        self.client_bus = open_virtual_bus(self.channel)
        self.server = CanRegisterServer(emulator, self.server_bus, node=node)
        pump = self.server.serve_pending if lockstep else None
        self.transport = CanTransport(self.client_bus, node=node, timeout_s=timeout_s, pump=pump)
        self.client = RegisterClient(self.transport)
        if not lockstep:
            self.server.start()

    def close(self) -> None:
        self.server.stop()
        self.client_bus.shutdown()
        self.server_bus.shutdown()

    def __enter__(self) -> "VirtualCanLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
