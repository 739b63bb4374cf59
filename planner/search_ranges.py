"""Ranges of the time-domain variables for the global baselines and the
random-start study: planner.md's table for the three-link problem (three
interior points per joint and the time scale), a derived box elsewhere.

Derived box (choice, docs/planner.md): an interior knot of joint j between
min(start, end) - pad and max(start, end) + pad with pad = max(0.2 rad, the
joint's move), clipped to the joint range if the problem has one; the time
scale between 0.2 and 2 times the initial one.

>>> from planner.problem import load_problem
>>> lo, hi = variable_ranges(load_problem("three-link"), 3)
>>> lo.tolist()[:3], hi.tolist()[-1]
([-0.8, -0.1, 0.2], 20.0)
"""

from __future__ import annotations

import numpy as np

__all__ = ["THREE_LINK_RANGES", "variable_ranges"]

# planner.md, "Random-start study": per interior point (rows) and joint
# (columns) the (low, high) range; joint 2's third range is printed there as
# "0.2 .. -1.2" and read as 0.2 .. 1.2.
THREE_LINK_RANGES = {
    "points": [
        [(-0.8, 0.8), (-0.8, 0.8), (-0.8, 0.8)],
        [(-0.1, 0.9), (-0.1, 0.9), (-0.9, 0.2)],
        [(0.2, 1.2), (0.2, 1.2), (-1.2, -0.2)],
    ],
    "time_scale": (2.0, 20.0),
}


def variable_ranges(problem, n_interior: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the C2 variables with ``n_interior`` interior knots per
    joint, in :class:`~planner.variables.TimeDomainVariables` order (joint
    major, then the time scale when it is free)."""
    J = problem.n_joints
    lo = np.zeros((J, n_interior))
    hi = np.zeros((J, n_interior))
    table = THREE_LINK_RANGES if (problem.robot_name == "three-link" and n_interior == 3
                                  and J == 3) else None
    for j in range(J):
        a, b = sorted((float(problem.q_start[j]), float(problem.q_end[j])))
        pad = max(0.2, b - a)
        for k in range(n_interior):
            if table is not None:
                lo[j, k], hi[j, k] = table["points"][k][j]
            else:
                lo[j, k], hi[j, k] = a - pad, b + pad
    if problem.joint_range is not None and table is None:
        jmin, jmax = problem.joint_range
        lo = np.maximum(lo, np.asarray(jmin)[:, None])
        hi = np.minimum(hi, np.asarray(jmax)[:, None])
    lo, hi = lo.ravel(), hi.ravel()
    if problem.free_time:
        w = problem.time_initial
        t_lo, t_hi = table["time_scale"] if table is not None else (0.2 * w, 2.0 * w)
        lo, hi = np.append(lo, t_lo), np.append(hi, t_hi)
    return lo, hi
