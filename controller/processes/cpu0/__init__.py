"""CPU_0: one server per device (RTI-600 A/D card, motor state, hand
controller, force sensor), the LOOPREAD loops, and the data dump."""
