"""The software under test as processes, one module (or folder) per original
CPU: ``cpu0`` (sensor servers), ``cpu1`` (path planning and upload), ``cpu2``
(control). Each has ``main(config)``; station.processes names them with the
hardware's."""
