"""Homing state machine against a small fake joint (a lagging position servo,
a home edge switch and a reference pulse once per motor revolution)."""

import math

import pytest

from controller.homing import HomingSpeeds, JointHoming, Phase

REV = 2 * math.pi * 0.01          # one motor revolution in joint angle (100:1)
PULSE = 0.0                       # the reference pulse taken as home
EDGE = PULSE + 0.5 * REV          # the home edge half a revolution on the positive side


class FakeJoint:
    """q follows the setpoint through a first-order lag (tau 0.1 s), sampled every 10 ms."""

    def __init__(self, q):
        self.q = q
        self.latched = False

    def move(self, setpoint, latch_enabled, dt=0.01):
        q0 = self.q
        self.q += (setpoint - self.q) * (1 - math.exp(-dt / 0.1))
        if latch_enabled and math.floor((q0 - PULSE) / REV) != math.floor((self.q - PULSE) / REV):
            self.latched = True
        if not latch_enabled:
            self.latched = False


def home(q_start, speeds=HomingSpeeds(), edge=EDGE, cycles=20000):
    joint = FakeJoint(q_start)
    h = JointHoming(0, speeds, 0.01)
    sp, phases, latch = q_start, [], False
    for _ in range(cycles):
        cmd = h.step(side_negative=joint.q < edge, latched=joint.latched, q=joint.q, setpoint=sp)
        if not phases or phases[-1] is not cmd.phase:
            phases.append(cmd.phase)
        if cmd.phase in (Phase.DONE, Phase.FAILED):
            return cmd, phases, joint
        sp, latch = cmd.setpoint, cmd.latch_enable
        joint.move(sp, latch)
    raise AssertionError("homing did not end")


@pytest.mark.parametrize("q_start", [EDGE + 0.3, EDGE + 0.002, EDGE - 0.002, EDGE - 0.3])
def test_finds_the_same_pulse_from_either_side(q_start):
    cmd, phases, joint = home(q_start)
    assert cmd.phase is Phase.DONE
    # the pulse taken is the one at home, found within the creep's motion of a cycle
    assert cmd.zero_at == pytest.approx(PULSE, abs=0.5 * HomingSpeeds().creep * 0.01 + 1e-6)
    assert phases[-3:] == [Phase.LATCH, Phase.CREEP, Phase.DONE]
    assert Phase.APPROACH in phases        # the last approach is always the slow one from below


def test_seek_direction_follows_the_side_bit():
    h = JointHoming(0, HomingSpeeds(), 0.01)
    assert h.step(side_negative=True, latched=False, q=0.0, setpoint=0.0).setpoint > 0
    h = JointHoming(0, HomingSpeeds(), 0.01)
    assert h.step(side_negative=False, latched=False, q=0.0, setpoint=0.0).setpoint < 0


def test_no_edge_is_a_failure_after_max_travel():
    cmd, phases, _ = home(0.5, HomingSpeeds(max_travel=0.3), edge=-100.0)
    assert cmd.phase is Phase.FAILED
    assert "without finding home" in cmd.message


def test_bad_speeds_refused():
    from v15base.errors import UserError

    with pytest.raises(UserError, match="creep"):
        HomingSpeeds(creep=0.0).validated()
