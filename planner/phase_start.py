"""Phase-space control vertices from a time-domain trajectory (the reference
V15 run derived them by hand from its time-domain optimum; this does it
automatically).

Per joint:

1. sample the time-domain trajectory densely and find where the velocity
   changes sign: each such point is a *crossing* (the joint turns; in phase
   space the curve crosses the thetadot = 0 axis at a right angle);
2. prune small loops: an arc between neighbouring axis points (ends and
   crossings) whose angle change is below ``prune`` times the joint's whole
   excursion is merged with its neighbours, its crossings dropped;
3. place ``vertices_per_arc`` vertices on every arc at equally spaced
   angles, with the time-domain velocity there, and crossing vertices
   (theta_c, 0) at the turning angles; a joint that does not move gets its
   two end vertices only;
4. fit (least squares, per joint) the interior vertices so that the phase
   curve, run in the trajectory's time, follows the time-domain angles and
   velocities and takes the same time. Each vertex's angle is bounded to its
   own slot of the arc and its velocity keeps the arc's sign, so the fitted
   curve always runs forwards and meets the axis only at the crossings.

>>> from planner.problem import load_problem
>>> p = load_problem("three-link")
>>> vs = phase_start_vertices(p.initial_time_domain(), vertices_per_arc=2)
>>> [v.shape[0] for v in vs], vs[2][-1].tolist()
([4, 4, 4], [-0.8, 0.0])
"""

from __future__ import annotations

from functools import partial

import numpy as np
from scipy.optimize import brentq, least_squares

from planner.bspline import PhaseCurve
from planner.phase_stages import build_curve, phase_trajectory
from planner.trajectory import TimeDomainTrajectory

__all__ = ["axis_times", "phase_start", "phase_start_vertices"]


def axis_times(traj: TimeDomainTrajectory, joint: int, samples: int = 2001,
               prune: float = 1e-3) -> np.ndarray:
    """Times of the joint's axis points: 0, every crossing (velocity sign
    change, located by root finding) after pruning small loops, T."""
    T = float(traj.duration)
    t = np.linspace(0.0, T, int(samples))
    s = traj.sample(t)
    q, qd = s.q[:, joint], s.qd[:, joint]
    sign = np.sign(qd)
    # carry signs over exact zeros so that a touch of the axis is no crossing
    for k in range(1, sign.size):
        if sign[k] == 0:
            sign[k] = sign[k - 1]
    cross = []
    for k in np.nonzero(sign[1:-1] * sign[2:] < 0)[0] + 1:
        f = lambda x: float(traj.sample([x]).qd[0, joint])  # noqa: E731
        a, b = t[k], t[k + 1]
        cross.append(brentq(f, a, b, xtol=1e-12) if f(a) * f(b) < 0 else 0.5 * (a + b))
    times = [0.0] + cross + [T]
    excursion = float(np.ptp(q))
    if excursion == 0.0:
        return np.array([0.0, T])

    def angle(x):
        return float(traj.sample([x]).q[0, joint])

    while len(times) > 2:
        amp = [abs(angle(b) - angle(a)) for a, b in zip(times[:-1], times[1:])]
        k = int(np.argmin(amp))
        if amp[k] >= prune * excursion:
            break
        if k == 0:
            del times[1]
        elif k == len(amp) - 1:
            del times[-2]
        else:
            del times[k:k + 2]
    return np.array(times)


def _initial_joint(traj, joint, times, K, samples):
    """Initial user vertices of one joint and the fit's bounds."""
    T = float(traj.duration)
    t = np.linspace(0.0, T, int(samples))
    s = traj.sample(t)
    q, qd = s.q[:, joint], s.qd[:, joint]
    sp = traj.spline
    q0, qe = float(sp.values[0, joint]), float(sp.values[-1, joint])
    qd0 = float(sp.slopes[0, joint] / traj.omega)
    qde = float(sp.slopes[-1, joint] / traj.omega)
    at = [float(traj.sample([x]).q[0, joint]) for x in times]
    at[0], at[-1] = q0, qe
    verts = [(q0, qd0)]
    free = []          # (vertex index, coordinate, lo, hi)
    last_gap = None
    for a in range(len(times) - 1):
        ta, tb = times[a], times[a + 1]
        tha, thb = at[a], at[a + 1]
        inside = (t >= ta) & (t <= tb)
        qa, qda = q[inside], qd[inside]
        direction = 1.0 if thb >= tha else -1.0
        vmax = float(np.max(np.abs(qda))) if qda.size else 1.0
        th = tha + np.arange(K + 2) / (K + 1) * (thb - tha)      # equal angles
        order = np.argsort(qa)
        if a > 0:
            half = 0.45 * min(last_gap, abs(th[1] - th[0]))
            free.append((len(verts) - 1, 0, tha - half, tha + half))
        for k in range(1, K + 1):
            v = float(np.interp(th[k], qa[order], qda[order]))
            v = direction * min(max(abs(v), 1e-3 * vmax), 4.0 * vmax)
            verts.append((float(th[k]), v))
            i = len(verts) - 1
            # disjoint slots keep the order; next to a rest end a vertex may
            # come close to it (a steep start needs a near first vertex)
            near_end_lo = a == 0 and k == 1
            near_end_hi = a == len(times) - 2 and k == K
            lo_t = th[k] - (0.95 if near_end_lo else 0.45) * abs(th[k] - th[k - 1]) * direction
            hi_t = th[k] + (0.95 if near_end_hi else 0.45) * abs(th[k + 1] - th[k]) * direction
            free.append((i, 0, min(lo_t, hi_t), max(lo_t, hi_t)))
            lo_v, hi_v = (1e-3 * vmax, 4.0 * vmax) if direction > 0 else (-4.0 * vmax, -1e-3 * vmax)
            free.append((i, 1, lo_v, hi_v))
        last_gap = abs(th[-1] - th[-2])
        if a < len(times) - 2:
            verts.append((thb, 0.0))      # a crossing at the turning angle, free along theta
    verts.append((qe, qde))
    return np.array(verts, float), free


def _joint_samples(curve: PhaseCurve, t: np.ndarray, T: float):
    tt, th, td, _ = curve.timeline
    own = float(tt[-1])
    if own <= 0.0:
        return np.full(t.size, th[0]), np.zeros(t.size), own
    f = T / own
    return np.interp(t, f * tt, th), np.interp(t, f * tt, td / f), own


def phase_start_vertices(traj: TimeDomainTrajectory, *, vertices_per_arc: int = 3,
                         prune: float = 1e-3, fit: bool = True, axis_fraction: float = 0.5,
                         points_per_segment: int = 64, samples: int = 2001,
                         fit_points: int = 101, velocity_weight: float = 0.5,
                         acceleration_weight: float = 0.1, max_fit_evaluations: int = 60,
                         axis_device: str = "curved",
                         axis_offset: float = 1.0 / 6.0) -> tuple[np.ndarray, ...]:
    """User control vertices per joint (ends, arc vertices, crossings)
    for a time-domain trajectory; see the module docstring."""
    if vertices_per_arc < 1:
        raise ValueError(f"vertices_per_arc must be at least 1, got {vertices_per_arc}")
    T = float(traj.duration)
    t_fit = np.linspace(0.0, T, int(fit_points))
    target = traj.sample(t_fit)
    out = []
    for j in range(traj.n_joints):
        q = traj.sample(np.linspace(0.0, T, int(samples))).q[:, j]
        q0, qe = float(traj.spline.values[0, j]), float(traj.spline.values[-1, j])
        if np.ptp(q) == 0.0:
            out.append(np.array([[q0, 0.0], [qe, 0.0]]))
            continue
        times = axis_times(traj, j, samples, prune)
        V0, free = _initial_joint(traj, j, times, vertices_per_arc, samples)
        if fit and free:
            curve = partial(build_curve, device=axis_device, axis_fraction=axis_fraction,
                            axis_offset=axis_offset, points_per_segment=points_per_segment)
            V0 = _fit_joint(V0, free, t_fit, target.q[:, j], target.qd[:, j],
                            target.qdd[:, j], T, curve, velocity_weight, acceleration_weight,
                            max_fit_evaluations)
        out.append(V0)
    return tuple(out)


def _fit_joint(V0, free, t, q_target, qd_target, qdd_target, T, curve, w_v, w_a, max_nfev):
    scale_q = max(float(np.ptp(q_target)), 1e-9)
    scale_v = scale_q / T
    scale_a = scale_q / T**2
    x0 = np.array([V0[i, c] for i, c, _, _ in free])
    lo = np.array([b[2] for b in free])
    hi = np.array([b[3] for b in free])
    x0 = np.clip(x0, lo, hi)

    def vertices(x):
        V = V0.copy()
        for (i, c, _, _), v in zip(free, x):
            V[i, c] = v
        return V

    bad = np.full(3 * t.size + 1, 1e3)

    def residuals(x):
        try:
            c = curve(vertices(x))
        except ValueError:
            return bad
        qb, qdb, own = _joint_samples(c, t, T)
        if not np.isfinite(own) or own <= 0.0:
            return bad
        qddb = np.gradient(qdb, t)
        return np.concatenate([(qb - q_target) / scale_q,
                               w_v * (qdb - qd_target) / scale_v,
                               w_a * (qddb - qdd_target) / scale_a,
                               [(own - T) / T]])

    res = least_squares(residuals, x0, bounds=(lo, hi), method="trf", x_scale="jac",
                        max_nfev=max_nfev)
    V = vertices(res.x)
    if curve(V).problems():
        return vertices(x0)      # (the slots make this unreachable; kept as a guard)
    return V


def phase_start(problem, traj: TimeDomainTrajectory, **options):
    """The problem's phase-space trajectory started from ``traj``."""
    options.setdefault("axis_fraction", problem.axis_fraction)
    options.setdefault("points_per_segment", problem.points_per_segment)
    period = options.pop("sample_period", None)
    device = options.setdefault("axis_device", "curved")
    offset = options.setdefault("axis_offset", 1.0 / 6.0)
    return phase_trajectory(problem, phase_start_vertices(traj, **options),
                            sample_period=period, device=device, axis_offset=offset)
