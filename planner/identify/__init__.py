"""Identify the robot from what the controller side measures: excitation
trajectories, the least-squares fit of friction and link-3 mass, the robot
file it writes (docs/identification.md)."""
