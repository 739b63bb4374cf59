"""Fixtures of the validation tests: small setpoint files (smooth moves from
the pick-and-place start), written like the planner writes them."""

from __future__ import annotations

import numpy as np
import pytest

from robot_model.parameters import load_robot
from controller.setpoint_file import write_setpoints

ROBOT = load_robot("v15")
Q_START = np.asarray(ROBOT.postures["pick_place_start"], dtype=float)
PERIOD = 0.01


def cosine_move(dq, seconds, hold_s=0.0):
    """(t, q): a cosine blend of dq from the start posture, then a hold."""
    n = int(round((seconds + hold_s) / PERIOD)) + 1
    t = np.arange(n) * PERIOD
    s = np.clip(t / seconds, 0.0, 1.0)
    return t, Q_START + (0.5 - 0.5 * np.cos(np.pi * s))[:, None] * np.asarray(dq, float)


@pytest.fixture
def setpoint_file(tmp_path):
    """make(t, q, name, **header) -> path of a setpoint file."""

    def make(t, q, name="move.sp", **header):
        path = tmp_path / name
        write_setpoints(path, t, q, header={"robot": "v15", "period_s": PERIOD, **header})
        return path

    return make
