"""The processes of a run, one module (or folder) per original CPU, plus the
hardware: ``hardware`` (emulated I/O cards and plant, the 1 ms time stamp),
``cpu0`` (sensor servers), ``cpu1`` (path planning and upload), ``cpu2``
(control). Each has ``main(config)``; :data:`PROCESS_MAINS` names them."""

__all__ = ["PROCESS_MAINS", "process_main"]

PROCESS_MAINS = {
    "hardware": "io_emulator.process:main",
    "cpu0": "controller.processes.cpu0.process:main",
    "cpu1": "controller.processes.cpu1.process:main",
    "cpu2": "controller.processes.cpu2:main",
}


def process_main(name: str):
    """The ``main(config)`` of process ``name`` (imported on use)."""
    import importlib

    module, func = PROCESS_MAINS[name].split(":")
    return getattr(importlib.import_module(module), func)
