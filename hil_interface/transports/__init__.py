"""Transports of the register protocol, one module each, found through a lazy
registry: a transport's missing dependency fails only when it is chosen.

- ``inprocess``: direct calls into a HardwareEmulator in this process;
- ``virtual``: CAN frames over python-can's virtual bus (in-process), served
  by a CanRegisterServer;
- ``zenoh``: CAN frames over our python-can interface carried by Eclipse Zenoh
  (``can.Bus(interface="zenoh", ...)``), across processes.
"""

from __future__ import annotations

import importlib

__all__ = ["TRANSPORTS", "transport_class"]

# name -> (module, class)
TRANSPORTS = {
    "inprocess": ("hil_interface.transports.inprocess", "InProcessTransport"),
    "can": ("hil_interface.transports.can_bus", "CanTransport"),
    "virtual": ("hil_interface.transports.virtual_can", "VirtualCanLink"),
    "zenoh": ("hil_interface.transports.zenoh_can", "ZenohCanBus"),
}


def transport_class(name: str):
    """The class registered under ``name`` (imported on first use)."""
    if name not in TRANSPORTS:
        raise KeyError(f"unknown transport {name!r}; known: {', '.join(TRANSPORTS)}")
    module, cls = TRANSPORTS[name]
    return getattr(importlib.import_module(module), cls)
