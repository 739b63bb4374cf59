"""CPU_2 guards the arm as a drive does (controller.follow_limits,
controller.control_cycle): what the step rule accepts the loop follows inside
the joint range and the following-error limit; what it cannot follow is
refused; servo power is read back every cycle. All in lockstep, against the
emulated hardware and the plant's true joint angles."""

from __future__ import annotations

import numpy as np
import pytest

from controller.fault_codes import Fault
from controller.follow_limits import follow_limits, trapezoid
from controller.pi_law import PiGains
from controller.setpoint_file import SetpointFileError, read_setpoints, write_setpoints
from hil_interface import addresses as A
from robot_model.parameters import load_robot
from station.in_process import InProcessRunner

ROBOT = load_robot("v15")
LIM = follow_limits("v15", 0.01)
RANGE_MIN = np.asarray(ROBOT.joint_min, float)
RANGE_MAX = np.asarray(ROBOT.joint_max, float)
Q0 = np.array([0.7853, -0.7853, -0.524])


def _fuzzed_trajectory(rng):
    """A chain of moves between random postures of the range less the margin
    (ends included), each joint at a random share of the speed and
    acceleration bounds (the worst case, 100 %, drawn often)."""
    lo, hi = LIM.joint_min, LIM.joint_max
    q = rng.uniform(lo, hi)
    start = q.copy()
    parts = [np.tile(q, (20, 1))]
    for _ in range(3):
        target = np.where(rng.random(3) < 0.3, np.where(rng.random(3) < 0.5, lo, hi),
                          rng.uniform(lo, hi))
        share_v = np.where(rng.random(3) < 0.5, 1.0, rng.uniform(0.3, 1.0, 3))
        share_a = np.where(rng.random(3) < 0.5, 1.0, rng.uniform(0.3, 1.0, 3))
        move = trapezoid(q, target, 0.9999 * share_v * LIM.speed, 0.999 * share_a * LIM.acceleration)
        parts += [move, np.tile(move[-1], (rng.integers(0, 40), 1))]
        q = move[-1]
    parts.append(np.tile(q, (150, 1)))
    return start, np.vstack(parts)


@pytest.mark.parametrize("seed", range(6))
def test_what_the_rule_accepts_stays_in_range_and_within_the_following_error(tmp_path, seed):
    start, sp = _fuzzed_trajectory(np.random.default_rng(seed))
    path = tmp_path / "fuzz.sp"
    write_setpoints(path, np.arange(len(sp)) * 0.01, sp, header={"robot": "v15"})
    sp = read_setpoints(path).q                  # what the reader accepts, as written
    with InProcessRunner(q_start=start) as run:
        rec = run.run(sp)
    assert not rec.faults.any(), rec.fault_history
    assert (rec.q_true >= RANGE_MIN).all() and (rec.q_true <= RANGE_MAX).all()
    error = np.abs(rec.setpoint - rec.q_measured).max(axis=0)
    assert (error < LIM.following_error).all()


def test_the_reported_ramp_is_refused_naming_the_line(tmp_path):
    # 0.04 rad per cycle from rest: it passed the old rule (the amplifier's
    # full-scale speed) but saturates the law; the loop's rule refuses it
    q = np.tile(Q0, (60, 1))
    q[10:, 0] += 0.04 * np.arange(1, 51)
    path = tmp_path / "ramp.sp"
    text = ['# [setpoints]', '# format = "v15hil-setpoints"', '# version = 1', '# robot = "v15"',
            '# period_s = 0.01', '# joints = 3', f'# lines = {len(q)}',
            '# columns = ["t", "q1", "q2", "q3"]', '#']
    text += [" ".join(f"{x:.9g}" for x in [k * 0.01, *row]) for k, row in enumerate(q)]
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(SetpointFileError, match=r"ramp.sp: line 20: joint 1 steps 0.04 rad, more than the loop can follow"):
        read_setpoints(path)


def test_a_ramp_beyond_the_speed_bound_is_refused_by_cpu2():
    # a source that skips the reader (an outside CPU_1): CPU_2 applies the same rule
    v = 1.2 * LIM.speed[0]
    sp = np.tile(Q0, (120, 1))
    sp[20:, 0] += v * 0.01 * np.arange(1, 101)
    with InProcessRunner(q_start=Q0) as run:
        rec = run.run(sp)
    assert rec.faults[-1] & Fault.SETPOINT_STEP
    assert np.abs(rec.q_true[:, 0] - Q0[0]).max() < 0.02


def test_a_loop_that_cannot_follow_latches_the_following_error():
    # the operator lowered the law's output clip: an admissible ramp is then
    # more than the loop can follow; the lag grows past the limit and CPU_2 stops
    sp = np.vstack([np.tile(Q0, (10, 1)),
                    trapezoid(Q0, Q0 + [-2.5, 0, 0], LIM.speed, LIM.acceleration),
                    np.tile(Q0 + [-2.5, 0, 0], (50, 1))])
    with InProcessRunner(q_start=Q0) as run:
        run.cycle.request_parameters(PiGains(limit=300))
        rec = run.run(sp)
    k = int(np.argmax(rec.faults & Fault.FOLLOWING_ERROR > 0))
    assert k > 0 and "more than the loop can explain" in rec.fault_history[0].detail
    assert not rec.servo_on[k] and rec.servo_on[k - 1]
    lag = np.abs(rec.setpoint[k - 1, 0] - rec.q_measured[k, 0])
    assert LIM.following_error[0] < lag < LIM.following_error[0] + 2 * LIM.step[0]
    assert (rec.q_true >= RANGE_MIN).all() and (rec.q_true <= RANGE_MAX).all()


def test_a_setpoint_outside_the_range_less_the_margin_is_refused():
    sp = np.vstack([np.tile(Q0, (20, 1)), trapezoid(Q0, [0.7853, 0.5, -0.524], LIM.speed,
                                                    LIM.acceleration)])
    with InProcessRunner(q_start=Q0) as run:
        rec = run.run(sp)
    assert rec.faults[-1] & Fault.SETPOINT_RANGE
    # the last good setpoint held; then the servos are off (the arm braked)
    assert rec.setpoint[rec.servo_on, 1].max() <= LIM.joint_max[1] + 1e-12
    assert (rec.q_true[:, 1] <= RANGE_MAX[1]).all()


def test_a_homed_joint_outside_its_range_is_a_fault():
    q = Q0 + [3.06 - Q0[0], 0, 0]          # beyond joint 1's 3.05 rad
    with InProcessRunner(q_start=q) as run:
        rec = run.run(None, 0.05)
    assert rec.faults[-1] & Fault.JOINT_RANGE and not rec.servo_on[-1]


def _relay(level):
    def act(run):
        run.emulator.write(A.SERVO_ENABLE_CARD0, 8, level)     # as a stranger's register write
    return act


def test_servo_power_read_back_latches_within_20_ms_and_power_from_outside_moves_nothing():
    acts = {50: _relay(0), 80: _relay(1)}
    # the case of the report: power cut from outside, the planner's setpoints
    # move on (joint 1 by 0.5 rad), power switched on again from outside
    move = trapezoid(Q0, Q0 + [0.5, 0, 0], 0.5 * LIM.speed, 0.5 * LIM.acceleration)
    sp = np.vstack([np.tile(Q0, (55, 1)), move, np.tile(move[-1], (100, 1))])[:160]
    with InProcessRunner(q_start=Q0) as run:
        rec = run.run(sp, on_cycle=lambda r, k: acts[k](r) if k in acts else None)
        assert not run.emulator.servo_powered
    # cut between cycles 49 and 50: seen and latched in cycle 50 (within 20 ms)
    assert rec.servo_on[49] and not rec.servo_on[50]
    assert rec.faults[50] & Fault.SERVO_POWER
    details = [f.detail for f in rec.fault_history if f.fault is Fault.SERVO_POWER]
    assert "lost with the relays commanded closed" in details[0]
    # power back from outside at 80: CPU_2 sees it and writes the relays open
    # again; nothing moves (joints 2 and 3 braked, joint 1 without a command)
    assert not rec.servo_on[50:].any()
    assert any("on with the relays commanded open" in m.text for m in rec.messages
               if m.t_ms == round(rec.t[80] * 1000))
    assert np.abs(rec.q_true[50:] - rec.q_true[50]).max() < 1e-3


def test_power_returns_only_through_acknowledge_and_a_fresh_hold():
    acts = {30: _relay(0), 60: lambda r: r.emulator.set_input("error_acknowledge", True),
            61: lambda r: r.emulator.set_input("error_acknowledge", False)}
    with InProcessRunner(q_start=Q0) as run:
        rec = run.run(np.tile(Q0, (120, 1)),
                      on_cycle=lambda r, k: acts[k](r) if k in acts else None)
    assert not rec.servo_on[30:60].any()
    assert rec.servo_on[-1] and rec.faults[-1] == 0
    k = int(np.argmax(rec.servo_on[60:])) + 60
    # the re-enable holds the posture where the arm stands (the integral preset):
    # no jump when the power returns
    assert np.abs(rec.q_true[k:] - rec.q_true[k]).max() < 0.003


def test_the_first_setpoint_after_a_hold_is_judged_from_the_held_posture():
    # re-enabled after a fault at the posture where the arm stands, a planner
    # still sending its old path's setpoints far from there is refused
    acts = {30: _relay(0), 60: lambda r: r.emulator.set_input("error_acknowledge", True),
            61: lambda r: r.emulator.set_input("error_acknowledge", False)}
    sp = np.tile(Q0, (120, 1))
    sp[62:, 0] += 0.1                       # the planner moved on meanwhile
    with InProcessRunner(q_start=Q0) as run:
        rec = run.run(sp, on_cycle=lambda r, k: acts[k](r) if k in acts else None)
        steps = [f for f in run.cycle.faults.history if f.fault is Fault.SETPOINT_STEP]
    assert steps and "setpoint steps 0.1" in steps[0].detail
    assert np.abs(rec.q_true[:, 0] - Q0[0]).max() < 0.01
