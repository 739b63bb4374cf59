"""Software encoder: rollover of the 16-bit counters, the jump threshold
derived from the motor's physical speed limit."""

import math

import pytest

from controller.software_encoder import SoftwareEncoder, max_counts_per_cycle, unwrap_difference
from robot_model.parameters import load_robot


@pytest.mark.parametrize("new, old, diff", [
    (5, 65530, 11),          # overflow counting up
    (65530, 5, -11),         # underflow counting down
    (40000, 10000, 30000),   # large but legal
    (0, 32768, -32768),
])
def test_unwrap_difference(new, old, diff):
    assert unwrap_difference(new, old) == diff


def test_extended_count_over_many_rollovers():
    enc = SoftwareEncoder([65000], max_step=3000)
    true, raw = 0, 65000
    for _ in range(200):                      # +2500 counts per cycle, 500000 in all
        true += 2500
        raw = (raw + 2500) % 65536
        assert enc.update([raw]) == []
    assert enc.counts == [true]
    for _ in range(300):                      # and back down through zero
        true -= 2500
        raw = (raw - 2500) % 65536
        enc.update([raw])
    assert enc.counts == [true]


def test_jump_is_reported_and_not_counted():
    enc = SoftwareEncoder([0, 0, 0], max_step=100)
    assert enc.update([50, 0, 0]) == []
    assert enc.update([50, 5000, 0]) == [(1, 5000)]
    assert enc.counts == [50, 0, 0]


def test_jump_threshold_follows_motor_speed_limit():
    robot = load_robot("v15")
    limit = max_counts_per_cycle(robot, 0.010, margin=1.0)
    # about 4000 rpm (io.md): the amplifier's full scale and the supply's
    # no-load speed both lie near there
    rpm_amp = robot.amplifier.v_in_max / robot.amplifier.K_tach * 60 / (2 * math.pi)
    assert 3900 < rpm_amp < 4100
    counts_4000rpm = 4000 * 4000 / 60 * 0.010
    assert counts_4000rpm < limit < 1.2 * counts_4000rpm
    # linear in the period and the margin
    assert max_counts_per_cycle(robot, 0.020, margin=1.0) == pytest.approx(2 * limit, abs=1)
    assert max_counts_per_cycle(robot, 0.010) == pytest.approx(1.5 * limit, abs=1)
    # and well inside what the 16-bit rollover logic can tell apart
    assert max_counts_per_cycle(robot, 0.010) < 32768
