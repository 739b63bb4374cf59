"""Fixtures of the controller tests: in-process runners that are always closed,
and the physical figures the expectations are computed from."""

import math

import numpy as np
import pytest

from io_emulator.io_parameters import load_io
from robot_model.parameters import load_robot

ROBOT = load_robot("v15")
IO = load_io("v15")     # the hardware's figures: the physics the expectations follow
Q_START = np.asarray(ROBOT.postures["pick_place_start"], dtype=float)
COUNT = 2 * math.pi / IO.encoder_counts_per_rev * 0.01     # rad of joint per encoder count
T_DIAG = np.abs(np.diag(ROBOT.drives.motor_to_joint))
# joint speed per servo count through the amplifier's velocity loop (rad/s)
SPEED_PER_COUNT = IO.K_DAC / ROBOT.amplifier.K_tach * T_DIAG


@pytest.fixture
def runner():
    """make(**kwargs) -> InProcessRunner, closed after the test."""
    from station.in_process import InProcessRunner

    made = []

    def make(**kwargs):
        r = InProcessRunner(**kwargs)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()
