"""The emulated I/O hardware of the Reis V15 research controller: two Reis I/O
cards, the RTI-600 A/D card and the force-sensor A/D board as a register map
around the plant FMU (:mod:`io_emulator.hardware`), reached over a CAN register
protocol (:mod:`hil_interface.protocol`, :mod:`hil_interface.client`,
:mod:`hil_interface.transports`). docs/io_registers.md, docs/can_protocol.md,
docs/io_script.md and docs/faults.md describe it."""
