"""Impedance-control scenarios: a contact environment, the force loop, metrics."""
