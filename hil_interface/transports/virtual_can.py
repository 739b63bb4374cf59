"""python-can's virtual bus (``interface="virtual"``, in-process), on which the
register protocol runs between a client and a server of one process
(:class:`station.virtual_link.VirtualCanLink` wires the two).
"""

from __future__ import annotations

import can

__all__ = ["open_virtual_bus"]


def open_virtual_bus(channel: str) -> can.BusABC:
    """A python-can virtual bus on ``channel`` (shared by this process only)."""
    return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
