"""Experiment harnesses on the station: fault scenarios, impedance scenarios."""
