"""Planner-to-execution validation: execute a setpoint file on the emulated
robot, measure its energy from the RTI-600's sampled channels as the
original experiment measured the real robot, compare with the model; the
report of the V15 pick-and-place (docs/validation.md)."""
