"""The process runtime both sides run on: periods, the lockstep clock, Zenoh key expressions, the run's configuration."""
