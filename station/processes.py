"""The processes of a run, by name: ``hardware`` (the emulated I/O cards and
plant, the 1 ms time stamp: io_emulator), ``cpu0`` (sensor servers), ``cpu1``
(path planning and upload), ``cpu2`` (control): controller. Each has
``main(config)``. The station names both sides; a child imports only its own
(each process's modules cost up to a second to import: docs/runtime.md,
"Start-up").

>>> sorted(PROCESS_MAINS)
['cpu0', 'cpu1', 'cpu2', 'hardware']
"""

from __future__ import annotations

import importlib

__all__ = ["PROCESS_MAINS", "process_main"]

PROCESS_MAINS = {
    "hardware": "io_emulator.process:main",
    "cpu0": "controller.processes.cpu0.process:main",
    "cpu1": "controller.processes.cpu1.process:main",
    "cpu2": "controller.processes.cpu2:main",
}


def process_main(name: str):
    """The ``main(config)`` of process ``name``, imported now (start-up cost:
    only the process that runs it pays for its modules)."""
    module, func = PROCESS_MAINS[name].split(":")
    return getattr(importlib.import_module(module), func)
