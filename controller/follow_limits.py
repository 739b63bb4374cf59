"""The one rule for a trajectory the robot can follow (docs/setpoint_files.md,
"the step rule"), and the supervision bounds CPU_2 derives from the same
loop: what bounds a setpoint step and where a setpoint may lie, wherever a
trajectory enters (the file planner, ``v15 validate``, the planner's writer,
the operator page's file chooser, CPU_1's planners) and in CPU_2, whatever
the setpoint's source.

A new setpoint reaches the controller at one of its cycles and is applied in
that cycle, however long the file's own period: the bounds come from the
robot, the controller's commissioning gains (the PI law's defaults,
:class:`controller.pi_law.PiGains`) and the controller period ``T`` (the
shorter of the controller's and the setpoint source's period when the
source is faster), never from the file's ``period_s`` alone. They are what
the *loop* can follow, each with the reserve ``FOLLOW_RESERVE`` (90 %):

- speed: a joint steps at most ``v_max T``. With the velocity-servo
  amplifier the controller commands motor speed, ``K_DAC count / K_tach``,
  and its output is clipped at ``limit`` counts (1000): ``v_max = |T_mj| @
  min(v_in_max, limit K_DAC) / K_tach`` (2.04 rad/s for the V15, not the
  amplifier's 4.17 rad/s full scale: a faster ramp saturates the law and its
  tracking error grows without bound). With a linear amplifier, ``V_cc /
  K_m`` (the no-load speed at full supply);
- acceleration: two successive steps differ by at most ``a_max T^2``, with
  ``a_max`` what the current limit gives each motor in the worst posture of
  the joint range: ``(K_m i_max - |gravity| - friction at v_max) / J_jj``,
  ``J = diag(J_a) + T^T M(q) T`` the inertia at the motor shafts
  (pinocchio), gravity and inertia maximised over a grid of the range, each
  motor on its own (the reserve covers the others' coupling torque);
- joint range: a setpoint lies inside the robot's range less ``margin``,
  ``MARGIN_FACTOR`` (1.3) times the largest overshoot of the loop's model;
- following error: CPU_2 latches a fault when a joint is further from its
  setpoint than ``FOLLOWING_FACTOR`` (3) times the model's largest lag (room
  for an arm heavier or stiffer in friction than the one commissioned: on
  drawn truths of the identification, +-20 % masses and up to 3 times the
  friction, joint 2 lagged up to 0.40 rad, twice the model's lag).

The loop's model is the PI law itself (:class:`controller.pi_law.PiLaw`, the
commissioning gains) on an ideal velocity servo, driven by the hardest
setpoints the rule admits: every joint at once at full speed, at 10 % to
100 % of the acceleration bound, stopping, or reversing at once (the lag of
the stop and of the new move add up). For the V15: overshoot 0.13 rad, lag
0.22 rad, so margin 0.17 rad and a following-error limit of 0.65 rad; on
the emulated robot (the FMU with its drives and gravity) fuzzed trajectories
of the rule stay 0.035 rad or more inside the range and within 41 % of the
limit (tests/reliability/test_drive_supervision.py).

Without a velocity servo (the planners' generic arms, which CPU_2 does not
drive) the bounds are the drive's own: the no-load speed and the current
limit's torque on the rotor alone; the margin is 0 and no following error
is known.

>>> lim = follow_limits("v15", 0.01)
>>> [round(float(x), 4) for x in lim.step]
[0.0184, 0.0184, 0.0186]
>>> [round(float(x), 6) for x in lim.step_change]
[0.001346, 0.000523, 0.003604]
>>> [round(float(x), 3) for x in lim.margin], [round(float(x), 3) for x in lim.following_error]
([0.174, 0.16, 0.178], [0.645, 0.593, 0.651])
>>> lim.first_violation([[0, 0, 0], [0, 0, 0], [0.001, 0, 0], [0.002, 0, 0]]) is None
True
>>> lim.first_violation([[0, 0, 0], [0, 0, 0], [0.01, 0, 0]])[:3]      # from rest at once
(2, 0, 'acceleration')
>>> lim.first_violation([[0, 0, 0], [2.9, 0, 0]])[:3]
(1, 0, 'range')
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from robot_model.parameters import Robot, load_robot

__all__ = ["CONTROLLER_PERIOD_S", "FOLLOWING_FACTOR", "FOLLOW_RESERVE", "RANGE_SLACK",
           "FollowLimits", "follow_limits", "trapezoid"]

CONTROLLER_PERIOD_S = 0.01      # CPU_2's period unless a run says otherwise
MARGIN = 1e-6                   # relative slack for rounding of written numbers
RANGE_SLACK = 1e-6              # rad: the same for the range (a file's 9 digits)
FOLLOW_RESERVE = 0.9            # the share of the loop's speed and acceleration a trajectory may use
FOLLOWING_FACTOR = 3.0          # following-error limit over the loop model's largest lag
MARGIN_FACTOR = 1.3             # joint-range margin over the loop model's largest overshoot
_GRID = 9                       # postures per joint of the worst-case inertia search


@dataclass(frozen=True)
class FollowLimits:
    """Per-joint bounds of the setpoints at controller period ``period_s``."""

    robot: str
    period_s: float
    speed: np.ndarray           # rad/s, joint side
    acceleration: np.ndarray    # rad/s^2, joint side
    joint_min: np.ndarray       # rad: the robot's range less the margin
    joint_max: np.ndarray
    margin: np.ndarray          # rad: what the loop may overshoot (0 if unknown)
    following_error: np.ndarray | None   # rad: CPU_2's limit (None: not known)

    @property
    def step(self) -> np.ndarray:
        """Largest change of a joint angle from one setpoint to the next (rad)."""
        return self.speed * self.period_s

    @property
    def step_change(self) -> np.ndarray:
        """Largest difference of two successive steps (rad)."""
        return self.acceleration * self.period_s ** 2

    def first_violation(self, q) -> tuple[int, int, str, float, float] | None:
        """The first row k of q (N, J) that breaks the rule: (k, joint,
        "range", "speed" or "acceleration", the value, the bound); None if
        it follows. A range violation's bound is the nearer end of the range."""
        q = np.asarray(q, float)
        if q.ndim != 2 or q.shape[0] < 1:
            return None
        out = ~((q >= self.joint_min - RANGE_SLACK) & (q <= self.joint_max + RANGE_SLACK))
        k0 = int(np.argmax(out.any(axis=1))) if out.any() else None
        k1 = k2 = None
        if q.shape[0] >= 2:
            d = np.diff(q, axis=0)
            bad = ~(np.abs(d) <= self.step * (1 + MARGIN) + 1e-12)
            dd = np.diff(d, axis=0)
            bad2 = ~(np.abs(dd) <= self.step_change * (1 + MARGIN) + 1e-9)
            k1 = int(np.argmax(bad.any(axis=1))) + 1 if bad.any() else None
            k2 = int(np.argmax(bad2.any(axis=1))) + 2 if bad2.any() else None
        first = min((k for k in (k0, k1, k2) if k is not None), default=None)
        if first is None:
            return None
        if first == k0:
            j = int(np.argmax(out[k0]))
            x = float(q[k0, j])
            bound = float(self.joint_min[j] if x < self.joint_min[j] else self.joint_max[j])
            return k0, j, "range", x, bound
        if first == k1:
            j = int(np.argmax(bad[k1 - 1]))
            return k1, j, "speed", float(abs(d[k1 - 1, j])), float(self.step[j])
        j = int(np.argmax(bad2[k2 - 2]))
        return k2, j, "acceleration", float(abs(dd[k2 - 2, j])), float(self.step_change[j])

    def describe(self, violation) -> str:
        """A violation of :meth:`first_violation` in words (without the row)."""
        _, j, kind, value, bound = violation
        ms = self.period_s * 1000.0
        if kind == "range":
            return (f"joint {j + 1} = {value:.6g} rad is outside its range less the "
                    f"{self.margin[j]:.3g} rad margin the loop needs "
                    f"[{self.joint_min[j]:.6g}, {self.joint_max[j]:.6g}] rad")
        if kind == "speed":
            return (f"joint {j + 1} steps {value:.4g} rad, more than the loop can follow "
                    f"({bound:.4g} rad in one {ms:g} ms controller cycle at the speed limit)")
        return (f"joint {j + 1} changes its step by {value:.4g} rad, more than the loop can "
                f"follow ({bound:.4g} rad per {ms:g} ms controller cycle at the current limit)")


def follow_limits(robot, period_s: float = CONTROLLER_PERIOD_S) -> FollowLimits | None:
    """The bounds of ``robot`` (a name of robots.toml or a Robot) at the
    controller period ``period_s``; None for an arm without drives in
    robots.toml (the single-link arm: no bound known)."""
    r = load_robot(robot) if isinstance(robot, str) else robot
    if not isinstance(r, Robot):
        return None
    speed, accel, margin, following = _loop_bounds(r)
    lo = np.asarray(r.joint_min, float) + margin
    hi = np.asarray(r.joint_max, float) - margin
    return FollowLimits(r.name, float(period_s), speed, accel, lo, hi, margin, following)


def _loop_bounds(r: Robot):
    """(speed, acceleration, margin, following error) of robot r, computed
    once per set of the figures they depend on."""
    key = (r.name, repr(r.drives), repr(r.amplifier), repr(r.friction), repr(r.links),
           repr(r.kinematics), tuple(r.joint_min), tuple(r.joint_max))
    if key not in _CACHE:
        _CACHE[key] = _compute(r)
    return tuple(x if x is None else x.copy() for x in _CACHE[key])


_CACHE: dict = {}


def _compute(r: Robot):
    d = r.drives
    T = np.asarray(d.motor_to_joint, float)
    Ta = np.abs(T)
    K_m = np.asarray(d.K_m, float)
    n = T.shape[1]
    amp = r.amplifier
    if amp is None:
        # a linear amplifier: the drive's own bounds (the planners' generic
        # arms; CPU_2 drives only the velocity servo)
        omega = float(d.V_cc) / K_m
        alpha = float(d.i_max) * K_m / np.asarray(d.J_a, float)
        return Ta @ omega, Ta @ alpha, np.zeros(n), None
    from controller.calibration import calibration
    from controller.pi_law import PiGains
    gains = PiGains().validated()
    k_dac = calibration(r).K_DAC
    v_in = min(float(amp.v_in_max), gains.limit * k_dac)
    omega = np.full(n, v_in / float(amp.K_tach))
    speed = FOLLOW_RESERVE * (Ta @ omega)
    accel = FOLLOW_RESERVE * (Ta @ _motor_acceleration(r, omega))
    lag, overshoot = _loop_response(r, gains, T * (k_dac / float(amp.K_tach)), speed, accel)
    return speed, accel, MARGIN_FACTOR * overshoot, FOLLOWING_FACTOR * lag


def _loop_response(r: Robot, gains, joint_speed_per_count, speed, accel):
    """(largest lag, largest overshoot) per joint of the loop's model - the
    PI law (:class:`controller.pi_law.PiLaw`, the commissioning gains) on an
    ideal velocity servo, joint speed = ``joint_speed_per_count @ counts`` -
    over the setpoints the rule admits at their hardest: every joint at once
    at full speed, at shares of the acceleration bound, stopping and
    reversing at once."""
    from controller.pi_law import PiLaw
    M = np.asarray(joint_speed_per_count, float) * gains.period
    lag = np.zeros(len(speed))
    overshoot = np.zeros(len(speed))
    span = np.full(len(speed), 3.0)
    for share in np.linspace(0.1, 1.0, 10):
        there = trapezoid(-span / 2, span / 2, speed, share * accel, gains.period)
        back = trapezoid(span / 2, -span / 2, speed, share * accel, gains.period)
        for sp in (there, np.vstack([there, back[1:]])):
            sp = np.vstack([sp, np.tile(sp[-1], (int(1.0 / gains.period), 1))])
            law = PiLaw.for_robot(r, gains)
            q = sp[0].copy()
            qs = np.empty_like(sp)
            for k, s in enumerate(sp):
                qs[k] = q
                q = q + M @ law.update(s, q)
            lag = np.maximum(lag, np.abs(sp - qs).max(axis=0))
            overshoot = np.maximum(overshoot, np.maximum((qs - sp.max(axis=0)).max(axis=0),
                                                         (sp.min(axis=0) - qs).max(axis=0)))
    return lag, overshoot


def trapezoid(q0, q1, v, a, period: float = CONTROLLER_PERIOD_S) -> np.ndarray:
    """Setpoints every ``period`` from q0 to q1 (per joint) at cruise speed v
    and acceleration a (arrays), every joint starting together and holding
    its end once there: the hardest motion of the rule when v and a are its
    bounds."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    cols = []
    for j in range(len(q0)):
        d = abs(q1[j] - q0[j])
        vj = min(v[j], np.sqrt(d * a[j]))
        if vj <= 0.0:
            cols.append(np.array([q0[j]]))
            continue
        ta = vj / a[j]
        total = 2 * ta + (d - vj * ta) / vj
        t = np.minimum(np.arange(int(np.ceil(total / period)) + 1) * period, total)
        x = np.where(t < ta, 0.5 * a[j] * t ** 2,
                     np.where(t < total - ta, 0.5 * a[j] * ta ** 2 + vj * (t - ta),
                              d - 0.5 * a[j] * (total - t) ** 2))
        cols.append(q0[j] + np.sign(q1[j] - q0[j]) * np.clip(x, 0.0, d))
    n = max(len(c) for c in cols)
    return np.column_stack([np.concatenate([c, np.full(n - len(c), c[-1])]) for c in cols])


def _motor_acceleration(r: Robot, omega) -> np.ndarray:
    """Per motor, the acceleration the current limit leaves at motor speed
    ``omega`` in the worst posture of the joint range (rad/s^2, motor side):
    ``(K_m i_max - max |gravity| - friction) / max J_jj``, each motor on
    its own (the reserve covers the coupling of the others)."""
    from robot_model.pinocchio_model import PinocchioArm
    arm = PinocchioArm(r)
    d = r.drives
    T = np.asarray(d.motor_to_joint, float)
    f = r.friction
    torque = np.asarray(d.K_m, float) * float(d.i_max) - (
        np.asarray(f.tau_mu, float) + np.asarray(f.K_f, float) * omega
        + np.asarray(f.K_f2, float) * omega ** 2)
    lo, hi = np.asarray(r.joint_min, float), np.asarray(r.joint_max, float)
    axes = [np.linspace(lo[j], hi[j], _GRID) for j in range(len(lo))]
    J_max = np.zeros(T.shape[1])
    g_max = np.zeros(T.shape[1])
    for q in itertools.product(*axes):
        J_max = np.maximum(J_max, np.diag(arm.motor_mass_matrix(q)))
        g_max = np.maximum(g_max, np.abs(T.T @ arm.gravity(q)))
    return np.maximum(torque - g_max, 0.0) / J_max
