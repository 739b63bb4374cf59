"""The off-line minimum-energy trajectory planner: spline and phase-space
trajectory representations, inverse-dynamics and closed-loop energy models,
barrier and penalty terms, Powell with knot refinement, problem and setpoint
files (docs/planner.md)."""
