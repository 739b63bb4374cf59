"""Direct collocation to the energy optimum of a problem's own model
(``v15 plan PROBLEM --method collocation``), solved by IPOPT through CasADi.

Transcription (trapezoidal, docs/planner.md "Collocation"): a uniform mesh
of N intervals over the motion time T (a variable when the problem's time is
free); the states are the joint angles and speeds at the N + 1 nodes, the
control one joint acceleration per interval (piecewise constant). The
trapezoidal defects are exact for the double integrator, so the trajectory
is piecewise quadratic: the result is a C1 cubic spline
(:func:`planner.splines.c1_cubic`) with the nodes as knots, exactly the
curve the NLP optimised, which every energy model then evaluates as it
evaluates any other method's result. The energy integral is Simpson's rule
on each interval (its two ends, with that interval's acceleration, and its
midpoint).

The model at each quadrature point is the problem's: joint torques from the
symbolic RNEA (:mod:`planner.collocation_dynamics`), plant.md's drives (rotor
inertia, coupling, friction, current, amplifier), and the supply power's
positive part, written exactly with epigraph variables (s >= 0, s >= each
piece of the power, minimise the integral of s). The friction's sign is the
smooth ``w / sqrt(w^2 + eps^2)``; ``eps`` is continued over a few solves
(``eps_schedule``, motor rad/s) toward the exact model, which then judges the
result. Limits: the problem's one set of constraints
(:mod:`planner.constraints`: the limited quantity, the supply voltage, the
joint range and speed, the step rule's acceleration), a ``margin`` inside
each. Penalty E3 is an epigraph term as well.

Exact pricing: each mesh's smoothed solve is priced by the exact evaluation
of the same (open-loop) model; when the two differ by more than
``pricing_tol`` (1 %), one more solve follows on that mesh with the exact
friction, its sign fixed at every quadrature point to the smoothed
solution's (:func:`motor_signs`) and each motor held to that direction, or
to rest. Refinement goes on until the energy settles *and* the NLP's figure
is within ``pricing_tol`` of the exact one, or the mesh limit.

Mesh refinement: N doubles (the previous smoothed solution warm-starts the
next mesh) until then. Dwells: :func:`snap_dwells`.

Closed-loop problems (the V15): the NLP uses the same robot's open-loop
(inverse-dynamics) model; every solve is judged in the closed-loop
evaluator, and the best is polished there in two stages by a direction-set
search whose line searches evaluate their probes as one batch
(:mod:`planner.batch_powell`; in parallel when the evaluator has an
executor, ``v15 plan --workers``): first a smooth time warp of each joint
(``polish_warp`` evaluations, :func:`warp_trajectory`: when each joint's
pulses happen), then smooth bumps added to its joints (the rest of
``polish``, :func:`bump_trajectory`).

A solve that fails is solved once more with the next coarser friction
smoothing of ``eps_schedule``, from that smoothing's own last solve; a
solver failure ends in one line on the log and the best admissible
trajectory met (the start at worst), never a traceback.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from planner.collocation_dynamics import SymbolicDrives, rnea_symbolic
from planner.energy_inverse import InverseDynamicsModel
from planner.batch_powell import minimise
from planner.evaluation import Evaluator
from planner.optimizer import MethodError, Optimizer, Result
from planner.setpoint_output import read_planned
from planner.splines import c1_cubic
from planner.trajectory import TimeDomainTrajectory
from robot_model.parameters import SingleLinkArm

__all__ = ["Collocation", "CollocationResult", "bump_trajectory", "snap_dwells",
           "warp_trajectory"]

log = logging.getLogger("v15.planner")  # v15base.log names the loggers

SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
EXACT_REST = 1e-6   # motor rad/s: below it, the exact-friction solve's motor rests (IPOPT's tolerance)


@dataclass
class CollocationResult(Result):
    """A collocation run: Result plus the NLP's own figures."""

    open_loop_energy_J: float | None = None
    exact_open_loop_energy_J: float | None = None
    solver: dict | None = None
    refinements: list | None = None

    def summary(self) -> dict:
        out = super().summary()
        out["open_loop_energy_J"] = self.open_loop_energy_J
        out["exact_open_loop_energy_J"] = self.exact_open_loop_energy_J
        out["pricing_error"] = _relative(self.open_loop_energy_J, self.exact_open_loop_energy_J)
        out["solver"] = dict(self.solver or {})
        out["refinements"] = list(self.refinements or [])
        return out


def _before(evaluation, fig, nearest, tol: float) -> bool:
    """Whether an inadmissible closed-loop solve (its evaluation and figures)
    is a better start for the polish than ``nearest``: one the NLP prices
    within ``tol`` of the exact model before one it does not, then the lower
    energy over the window (a move that does not end still has one), then
    the lower cost."""
    def key(e, f):
        unpriced = f["pricing_error"] is None or f["pricing_error"] > tol
        energy = e.result.energy_J
        return (unpriced, energy if energy is not None else float("inf"), e.cost)
    return key(evaluation, fig) < key(nearest[0], nearest[3])


def _relative(nlp, exact):
    """|nlp - exact| / |exact|, None when either is missing or not finite."""
    if nlp is None or exact is None or not np.isfinite(nlp) or not np.isfinite(exact) \
            or exact == 0:
        return None
    return abs(float(nlp) - float(exact)) / abs(float(exact))


def _joint_to_motor(robot) -> np.ndarray:
    """The matrix from joint to motor speeds (motor_to_joint's inverse)."""
    return np.linalg.inv(np.asarray(robot.drives.motor_to_joint, float))


def motor_signs(robot, trajectory, duration: float, N: int) -> np.ndarray:
    """Each motor's direction (-1, 0 or 1) at the NLP's quadrature points of
    an N-interval mesh over ``duration`` (columns: the intervals' starts,
    midpoints, ends, as :meth:`Collocation._solve` orders them), from the
    trajectory's motor speeds; 0 where the motor rests (below 1e-9 rad/s:
    the exact rests :func:`snap_dwells` makes)."""
    h = duration / N
    starts = np.arange(N) * h
    t = np.concatenate([starts, starts + 0.5 * h, starts + h])
    qd = trajectory.sample(np.clip(t, 0.0, trajectory.duration)).qd
    omega = qd @ _joint_to_motor(robot).T
    return np.where(np.abs(omega) < 1e-9, 0.0, np.sign(omega)).T


def snap_dwells(Q: np.ndarray, V: np.ndarray, tolerance, q_start, q_end):
    """Runs of two or more mesh nodes whose joint speed is within tolerance
    made exact rests: speed 0 and one angle (the end state's where the run
    touches an end, else the run's mean). The smoothed friction of the NLP
    costs almost nothing below eps, the exact model charges full friction
    to any motion however slow and nothing to a joint at rest, so a joint the
    NLP lets creep is, in the exact model, a joint that waits.
    Returns (Q, V, number of runs)."""
    Q, V = Q.copy(), V.copy()
    tol = np.broadcast_to(np.asarray(tolerance, float), (Q.shape[0],))
    runs = 0
    for j in range(Q.shape[0]):
        slow = np.abs(V[j]) <= tol[j]
        k = 0
        n = slow.size
        while k < n:
            if not slow[k]:
                k += 1
                continue
            m = k
            while m + 1 < n and slow[m + 1]:
                m += 1
            if m > k:
                if k == 0:
                    value = q_start[j]
                elif m == n - 1:
                    value = q_end[j]
                else:
                    value = Q[j, k:m + 1].mean()
                Q[j, k:m + 1] = value
                V[j, k:m + 1] = 0.0
                runs += 1
            k = m + 1
    return Q, V, runs


class _Model:
    """The problem's per-point model as CasADi functions."""

    def __init__(self, problem, eps: float, fixed_sign: bool = False) -> None:
        import casadi as ca  # deferred: start-up cost (casadi ~0.2 s), only collocation needs it

        robot = problem.robot
        J = problem.n_joints
        q, qd, qdd = ca.SX.sym("q", J), ca.SX.sym("qd", J), ca.SX.sym("qdd", J)
        sign = ca.SX.sym("sign", J) if fixed_sign else None
        self.single = isinstance(robot, SingleLinkArm)
        volts = []
        if self.single:
            tau = robot.inertia * qdd
            limited = tau
            pieces = [tau * qd] if problem.energy.actuator == "B2" else []
        else:
            drives = SymbolicDrives(robot)
            tau_j = rnea_symbolic(robot, q, qd, qdd)
            omega, tau_m, i = drives.motor(qd, qdd, tau_j, eps, sign)
            limited = tau_m if problem.quantity == "torque" else i
            pieces = drives.power_pieces(omega, i)
            volts = drives.voltage_pieces(omega, i)
        self.n_pieces = len(pieces)
        inputs = [q, qd, qdd] + ([sign] if sign is not None else [])
        self.f = ca.Function("point", inputs, [limited] + pieces + volts)


class Collocation(Optimizer):
    """Direct collocation with mesh refinement and friction continuation.

    :param mesh: intervals of the first mesh (default 8; 16 for closed-loop
        problems, the setting measured there).
    :param max_mesh: largest mesh; refinement stops there.
    :param rel_tol: refinement stops when the energy changes by less ...
    :param pricing_tol: ... and the NLP's energy is within this share of the
        exact evaluation of the same (open-loop) model; else it goes on to
        the mesh limit, and the JSON reports both figures.
    :param eps_schedule: smoothing of the friction sign, motor rad/s, one
        solve each on the first mesh (the last one on the finer meshes).
    :param margin: relative margin inside the limit of the limited quantity.
    :param max_iter: IPOPT iterations per solve.
    :param warm_start: a setpoint file to start from (else the problem's
        initial trajectory).
    :param polish: closed-loop problems: evaluations polishing the
        open-loop optimum in the closed loop (0: none), both stages.
    :param polish_warp: of these, the evaluations of the first stage, the
        time warp of each moving joint (0: bumps only).
    :param polish_bumps: smooth bumps per moving joint that polish varies.
    :param polish_step: their amplitude per unit of the search's variable (rad).
    :param polish_warp_step: the warp's amplitude per unit of the search's
        variable (each term's share of d(warped time)/d(time) - 1).
    :param polish_probe: the search's first step, in those units.
    :param exact_friction: solve once more with the exact friction where the
        smoothed solve's energy is more than ``pricing_tol`` off the exact
        evaluation.
    :param closed_loop_mesh: mesh limit of closed-loop problems (each of
        their evaluations is a 20 s closed-loop run).
    :param closed_loop_eps: the smallest friction smoothing of closed-loop
        problems (the exact-friction solve follows it: on the V15, 1 took the
        NLP from 45 s to 9 s and the result from 789 J to 774 J, priced
        within 0.3 % instead of 14 %; at 0.1 IPOPT stalled on 16 intervals).
    """

    name = "collocation"

    def __init__(self, mesh: int | None = None, max_mesh: int = 64, rel_tol: float = 1e-3,
                 eps_schedule=(1.0, 0.3, 0.1), margin: float = 0.003, max_iter: int = 600,
                 warm_start=None, polish: int = 900, polish_warp: int = 350,
                 polish_bumps: int = 5,
                 polish_step: float = 0.3, polish_warp_step: float = 0.2,
                 closed_loop_mesh: int = 32, closed_loop_eps: float = 1.0,
                 max_evaluations: int | None = None, pricing_tol: float = 0.01,
                 exact_friction: bool = True, polish_probe: float = 0.25) -> None:
        if mesh is not None and (mesh < 2 or max_mesh < mesh):
            raise MethodError(f"collocation: mesh {mesh} .. {max_mesh} intervals is not a range")
        self.mesh = None if mesh is None else int(mesh)
        self.max_mesh = int(max_mesh)
        self.rel_tol = float(rel_tol)
        self.pricing_tol = float(pricing_tol)
        self.exact_friction = bool(exact_friction)
        self.polish_probe = float(polish_probe)
        self.eps_schedule = tuple(float(e) for e in eps_schedule)
        if not self.eps_schedule or any(e <= 0 for e in self.eps_schedule):
            raise MethodError("collocation: the friction smoothing must be positive")
        self.margin = float(margin)
        self.max_iter = int(max_iter)
        self.warm_start = warm_start
        self.polish = int(polish)
        self.polish_warp = max(0, min(int(polish_warp), self.polish))
        self.polish_bumps = int(polish_bumps)
        self.polish_step = float(polish_step)
        self.polish_warp_step = float(polish_warp_step)
        if self.polish_bumps < 1:
            raise MethodError("collocation: polish needs at least one bump per joint")
        self.closed_loop_mesh = int(closed_loop_mesh)
        self.closed_loop_eps = float(closed_loop_eps)
        self.max_evaluations = max_evaluations
        self._scale = None
        self._inverse = None

    # ---------------------------------------------------------------- NLP

    def _solve(self, problem, N: int, eps: float, guess: TimeDomainTrajectory,
               rests: bool = False, warm: bool = True):
        """One NLP on N intervals from the guess: (trajectory, figures).
        ``eps`` 0: the exact friction, its sign fixed at every quadrature
        point to the guess's (:func:`motor_signs`), each motor held to it
        (a speed of that sign, or 0 where the guess rests)."""
        import casadi as ca  # deferred: start-up cost (casadi ~0.2 s), only collocation needs it

        J = problem.n_joints
        exact = eps == 0.0 and not isinstance(problem.robot, SingleLinkArm)
        model = _Model(problem, eps, fixed_sign=exact)
        opti = ca.Opti()
        Q = opti.variable(J, N + 1)
        V = opti.variable(J, N + 1)
        free = problem.free_time
        T = opti.variable() if free else problem.time_initial
        h = T / N
        opti.subject_to(Q[:, 0] == problem.q_start)
        opti.subject_to(V[:, 0] == problem.qd_start)
        opti.subject_to(Q[:, N] == problem.q_end)
        opti.subject_to(V[:, N] == problem.qd_end)
        A = opti.variable(J, N)
        y0, y1, v0, v1 = Q[:, :-1], Q[:, 1:], V[:, :-1], V[:, 1:]
        # trapezoidal collocation of q' = qd, qd' = a with a constant on each
        # interval: exact for the double integrator (q is the quadratic)
        opti.subject_to(ca.vec(v1 - v0 - h * A) == 0)
        opti.subject_to(ca.vec(y1 - y0 - 0.5 * h * (v0 + v1)) == 0)
        qm = y0 + 0.5 * h * v0 + 0.125 * h * h * A
        vm = v0 + 0.5 * h * A
        qs = ca.horzcat(y0, qm, y1)
        vs = ca.horzcat(v0, vm, v1)
        accs = ca.horzcat(A, A, A)
        fm = model.f.map(3 * N)
        if exact:
            signs = motor_signs(problem.robot, guess, float(guess.duration), N)
            outs = fm.call([qs, vs, accs, ca.DM(signs)])
            omega = ca.mtimes(ca.DM(_joint_to_motor(problem.robot)), vs)
            for j, k in zip(*np.nonzero(signs == 0)):
                opti.subject_to(omega[j, k] == 0)
            for j, k in zip(*np.nonzero(signs != 0)):
                opti.subject_to(float(signs[j, k]) * omega[j, k] >= 0)
        else:
            outs = fm.call([qs, vs, accs])
        limited = outs[0]
        pieces = outs[1:1 + model.n_pieces]
        volts = outs[1 + model.n_pieces:]
        bounds = problem.constraints
        keep = 1.0 - self.margin
        lim = bounds.limit * keep
        opti.subject_to(opti.bounded(-lim, ca.vec(limited), lim))
        if bounds.supply_V is not None:
            # the supply voltage (planner.constraints), a margin inside it
            top = bounds.supply_V * keep
            for v in volts:
                opti.subject_to(ca.vec(v) <= top)
        if bounds.joint_min is not None:
            for j in range(J):
                opti.subject_to(opti.bounded(bounds.joint_min[j], qs[j, :], bounds.joint_max[j]))
        if bounds.speed is not None:
            for j in range(J):
                top = bounds.speed[j] * keep
                opti.subject_to(opti.bounded(-top, vs[j, :], top))
        if bounds.acceleration is not None:
            # the step rule's second differences: the acceleration, constant on an interval
            for j in range(J):
                top = bounds.acceleration[j] * keep
                opti.subject_to(opti.bounded(-top, A[j, :], top))
        objective = 0
        energy = 0
        S = None
        # scales: the energy of the guess, and its mean power per joint
        e_scale = max(abs(self._scale or 1.0), 1e-6)
        p_scale = e_scale / max(float(guess.duration), 1e-6) / J
        if model.n_pieces:
            S_var = opti.variable(J, 3 * N)
            S = p_scale * S_var
            opti.subject_to(ca.vec(S) >= 0)
            for p in pieces:
                opti.subject_to(ca.vec(S - p) >= 0)
            w = ca.DM(np.concatenate([np.ones(N), 4 * np.ones(N), np.ones(N)]) / 6.0)
            energy = h * ca.sum1(ca.mtimes(S, w))
        if problem.energy.include_quiescent and not model.single:
            d = problem.robot.drives
            energy = energy + float(d.V_cc * d.I_quiescent) * J * T
        objective = T if problem.objective == "time" else energy
        pe = problem.penalties
        if free:
            opti.subject_to(T >= 1e-3 * problem.time_initial)
            opti.subject_to(T <= 10.0 * problem.time_initial)
            if pe.late_arrival and pe.t_p is not None and pe.K3 > 0:
                late = opti.variable()
                opti.subject_to(late >= 0)
                opti.subject_to(late >= T - pe.t_p)
                opti.set_initial(late, max(0.0, guess.duration - pe.t_p))
                objective = objective + pe.K3 * late
        opti.minimize(objective / (problem.time_initial if problem.objective == "time"
                                   else e_scale))
        # the guess
        T0 = float(guess.duration)
        t0 = np.linspace(0.0, T0, N + 1)
        g = guess.sample(t0)
        if rests:
            # the guess's exact rests (dwells made exact by snap_dwells) stay
            # rests: there the smoothed friction is exactly the model's 0
            rest = (g.qd.T == 0.0) & (guess.sample(t0 - 0.5 * T0 / N).qd.T == 0.0)
            rest |= (g.qd.T == 0.0) & (guess.sample(t0 + 0.5 * T0 / N).qd.T == 0.0)
            for j, k in zip(*np.nonzero(rest[:, 1:-1])):
                opti.subject_to(V[j, k + 1] == 0)
        opti.set_initial(Q, g.q.T)
        opti.set_initial(V, g.qd.T)
        opti.set_initial(A, np.diff(g.qd, axis=0).T / (T0 / N))
        if free:
            opti.set_initial(T, T0)
        if S is not None:
            gq = np.hstack([g.q.T[:, :-1], guess.sample(t0[:-1] + 0.5 * T0 / N).q.T, g.q.T[:, 1:]])
            opti.set_initial(S_var, 0.0 * gq + 1.0)
        ipopt = {"print_level": 0, "sb": "yes", "max_iter": self.max_iter, "tol": 1e-7,
                 "acceptable_tol": 1e-5, "mu_strategy": "adaptive"}
        if rests and warm:
            # warm start near the previous optimum: a small barrier keeps it there
            ipopt.update({"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6})
        opti.solver("ipopt", {"print_time": False, "error_on_fail": False, "expand": True},
                    ipopt)
        t_start = time.perf_counter()
        try:
            sol = opti.solve()
            stats = sol.stats()
            val = sol.value
        except RuntimeError as exc:  # casadi raises on evaluation errors
            log.debug("collocation: IPOPT stopped on %d intervals: %s", N, exc)
            stats = opti.stats()
            val = opti.debug.value
        solve_s = time.perf_counter() - t_start
        Tv = float(val(T)) if free else float(T)
        Qv, Vv = np.asarray(val(Q)).reshape(J, N + 1), np.asarray(val(V)).reshape(J, N + 1)
        e = float(val(energy)) if model.n_pieces or problem.energy.include_quiescent else None
        traj = TimeDomainTrajectory(c1_cubic(np.linspace(0.0, 1.0, N + 1), Qv.T, Tv * Vv.T), Tv)
        # the exact friction's dwells: the speeds IPOPT leaves where a motor must rest
        # (within its tolerance), which the exact model would charge full friction
        dwell = self._dwell_tolerance(problem, eps if eps > 0 else EXACT_REST)
        snapped = None
        if dwell is not None:
            Qs, Vs, n_snapped = snap_dwells(Qv, Vv, dwell, problem.q_start, problem.q_end)
            if n_snapped:
                snapped = TimeDomainTrajectory(
                    c1_cubic(np.linspace(0.0, 1.0, N + 1), Qs.T, Tv * Vs.T), Tv)
        status = str(stats.get("return_status", "unknown"))
        return traj, snapped, {"mesh_points": N + 1, "intervals": N, "eps": eps,
                      "energy_J": e, "duration_s": Tv, "status": status,
                      "iterations": int(stats.get("iter_count", 0)), "solve_s": solve_s,
                      "success": status in SUCCESS and bool(stats.get("success", True))}

    # ---------------------------------------------------------------- run

    def run(self, problem, *, representation=None, evaluator=None, initial=None) -> Result:
        if problem.energy.measure != "supply":
            raise MethodError(f"collocation: energy measure {problem.energy.measure!r} is not "
                              "supported (only 'supply')")
        ev = evaluator or Evaluator(problem)
        closed = problem.energy.model == "closed-loop"
        single = problem.energy.model == "single-link"
        t_run = time.perf_counter()
        start_evals = ev.evaluations
        if initial is None:
            initial = (read_planned(self.warm_start, problem)
                       if self.warm_start is not None else problem.initial_time_domain())
        init_eval = ev.evaluate(initial)
        self._scale = init_eval.result.energy_J
        best = (init_eval, initial)
        refinements = []
        guess = initial
        previous = None
        N = self.mesh or (16 if closed else 8)
        max_mesh = self.max_mesh if not closed else min(self.max_mesh, self.closed_loop_mesh)
        open_loop = None
        eps_final = None
        converged = False
        failures = []
        solved = {}   # eps: its last successful solve
        nearest = None  # closed loop: the inadmissible solve with the lowest cost
        while True:
            schedule = self.eps_schedule if eps_final is None else (eps_final,)
            if closed and eps_final is None:
                schedule = tuple(e for e in schedule if e >= self.closed_loop_eps) or schedule[:1]
            if single:   # no friction to smooth
                schedule = self.eps_schedule[-1:]
            elif self.exact_friction:
                # each mesh's last solve: the exact friction, its signs from the smoothed
                # solve before it; the next mesh starts from the smoothed one (its signs
                # may change there)
                schedule = tuple(schedule) + (0.0,)
            done_here = None
            schedule = list(schedule)
            retried = False
            while schedule:
                eps = schedule.pop(0)
                if eps == 0.0 and done_here is not None and done_here["pricing_error"] is not \
                        None and done_here["pricing_error"] <= self.pricing_tol:
                    break       # the smoothed solve is priced well enough
                raw, snapped, fig = self._solve(problem, N, eps, guess, rests=bool(refinements))
                if not fig["success"] and refinements:
                    # the small barrier of a warm start can stall: once more, cold
                    log.info("collocation: %s on %d intervals, solving again from a "
                             "full barrier", fig["status"], N)
                    first = fig
                    raw, snapped, fig = self._solve(problem, N, eps, guess, rests=True,
                                                    warm=False)
                    fig["iterations"] += first["iterations"]
                    fig["solve_s"] += first["solve_s"]
                traj = raw
                if snapped is not None:
                    # rests or creeping, judged by the problem's own model (for the
                    # closed loop: on the V15 the creeping guess led to 568 J, the
                    # one with rests, better in the open loop, to 617 J)
                    # (the exact friction's: always its rests, where IPOPT leaves motors
                    # at 1e-9 rad/s that the exact model charges full friction for)
                    use = eps == 0.0 or ev.evaluate(snapped).cost < ev.evaluate(raw).cost
                    fig["dwell_snapped"] = bool(use)
                    if use:
                        traj = snapped
                if closed:
                    fig["open_loop_evaluated_J"] = self._open_loop_cost(problem, ev, traj)
                evaluation = ev.evaluate(traj)
                if closed and snapped is not None:
                    # the closed loop may prefer the other one (held joints stick
                    # there and the PI integral holds them): a candidate too
                    other = raw if traj is snapped else snapped
                    e_other = ev.evaluate(other)
                    if e_other.admissible and e_other.cost < best[0].cost and fig["success"]:
                        best = (e_other, other)
                        open_loop = (fig["energy_J"], self._open_loop_cost(problem, ev, other))
                fig["evaluated_energy_J"] = evaluation.result.energy_J
                fig["admissible"] = evaluation.admissible
                exact = fig.get("open_loop_evaluated_J", fig["evaluated_energy_J"])
                fig["pricing_error"] = _relative(fig["energy_J"], exact)
                refinements.append(fig)
                if not fig["success"]:
                    failures.append(f"IPOPT ended with {fig['status']} on {N} intervals "
                                    f"(eps {eps:g})")
                    log.warning("collocation: %s", failures[-1])
                    if eps == 0.0:
                        continue    # the smoothed solve stands for this mesh
                    coarser = [e for e in self.eps_schedule if e > eps]
                    if coarser and not retried:
                        # once more with the next coarser friction smoothing (on the
                        # improved-friction V15, 32 intervals stall at 0.3, converge at 1)
                        retried = True
                        schedule = [min(coarser)]
                        # from that smoothing's own last solve, if there was one
                        guess = solved.get(min(coarser), guess)
                        log.info("collocation: %d intervals again with eps %g", N, min(coarser))
                        continue
                    break   # the rest of the schedule would start from a failed solve
                done_here = fig
                if eps > 0.0:
                    guess, eps_final = traj, eps
                    solved[eps] = traj
                if evaluation.admissible and evaluation.cost < best[0].cost:
                    best = (evaluation, traj)
                    open_loop = (fig["energy_J"], exact)
                elif closed and (nearest is None or _before(evaluation, fig, nearest,
                                                            self.pricing_tol)):
                    # not admissible in the closed loop (the open-loop optimum brakes
                    # late and leaves the loop behind, so its move does not end): the
                    # polish starts from the priced solve of the lowest energy if none is
                    nearest = (evaluation, traj, (fig["energy_J"], exact), fig)
            if done_here is None:
                break
            value = (done_here["duration_s"] if problem.objective == "time"
                     else done_here["energy_J"])
            priced = done_here["pricing_error"] is None or \
                done_here["pricing_error"] <= self.pricing_tol
            if previous is not None and abs(value - previous) <= self.rel_tol * abs(previous) \
                    and priced:
                converged = True
                break
            if 2 * N > max_mesh:
                break
            previous = value
            N *= 2
        trajectory = best[1]
        evaluation = best[0]
        last = [r for r in refinements if r["eps"] > 0 or r["success"]][-1]
        if not last["success"]:
            stopped = failures[-1]
        elif converged:
            stopped = (f"energy changed by < {100 * self.rel_tol:g} % on refinement, the NLP's "
                       f"within {100 * self.pricing_tol:g} % of the exact evaluation")
        else:
            stopped = f"mesh limit {max_mesh} intervals reached"
        if failures and last["success"]:
            stopped += "; " + "; ".join(failures)
        if closed and trajectory is initial and nearest is not None:
            evaluation, trajectory, open_loop = nearest[:3]
        if closed and self.polish > 0 and trajectory is not initial:
            trajectory, evaluation = self._polish(problem, ev, trajectory)
        solver = {"status": last["status"],
                  "iterations": sum(r["iterations"] for r in refinements),
                  "mesh_points": refinements[-1]["mesh_points"],
                  "solve_s": sum(r["solve_s"] for r in refinements)}
        if not evaluation.admissible or evaluation.cost > init_eval.cost:
            if init_eval.cost <= evaluation.cost:
                trajectory, evaluation = initial, init_eval
        return CollocationResult(
            self.name, getattr(trajectory, "kind", "c1"), problem.name, init_eval, evaluation,
            trajectory, ev.evaluations - start_evals, ev.calls, ev.cache_hits,
            time.perf_counter() - t_run, [], stopped, [], [], initial,
            open_loop_energy_J=None if open_loop is None else open_loop[0],
            exact_open_loop_energy_J=None if open_loop is None else open_loop[1],
            solver=solver, refinements=refinements)

    def _open_loop_cost(self, problem, ev, trajectory) -> float:
        """The trajectory's cost in the problem's model, or for a closed-loop
        problem in the same robot's inverse-dynamics model (the NLP's)."""
        if problem.energy.model != "closed-loop":
            return ev.evaluate(trajectory).cost
        if self._inverse is None:
            self._inverse = InverseDynamicsModel(problem.robot, 2001, quantity=problem.quantity,
                                                 limit=problem.limit)
        r = self._inverse.evaluate(trajectory)
        return r.energy_J if r.admissible else float("inf")

    @staticmethod
    def _dwell_tolerance(problem, eps: float):
        """Joint speed below which a run of mesh nodes is a dwell: eps (motor
        rad/s) through each joint's own gear ratio; None for the single link."""
        robot = problem.robot
        if isinstance(robot, SingleLinkArm):
            return None
        return eps * np.abs(np.diag(np.asarray(robot.drives.motor_to_joint, float)))

    def _polish(self, problem, ev, trajectory):
        """The open-loop optimum polished in the problem's own (closed-loop)
        model, from the optimum itself (zero warp, zero bumps), so the polish
        can only improve on it: the batched direction-set search of
        :mod:`planner.batch_powell` over a smooth time warp of each moving
        joint (:func:`warp_trajectory`), then over smooth bumps added to each
        moving joint (:func:`bump_trajectory`); each line search's probes go
        to the evaluator as one batch (``Evaluator.map``: the pool's workers
        side by side, the same result with any number of them).
        docs/planner.md, "Closed-loop problems", has the figures."""
        start = ev.evaluate(trajectory)
        if not hasattr(trajectory, "spline"):
            return trajectory, start
        moving = [j for j in range(problem.n_joints)
                  if np.ptp(trajectory.spline.values[:, j]) > 0.0]
        budget = self.polish if self.max_evaluations is None else min(
            self.polish, max(0, self.max_evaluations - ev.evaluations))
        if budget <= 0 or not moving:
            return trajectory, start
        K = self.polish_bumps
        best = [start, trajectory]
        warp_budget = min(self.polish_warp, budget)
        refused = 1e3 * max(abs(start.cost), 1.0)

        def warped(base, x):
            a = np.zeros((problem.n_joints, K))
            a[moving] = np.asarray(x).reshape(len(moving), K) * self.polish_warp_step
            return warp_trajectory(base, a)

        def bumped(base, x):
            c = np.zeros((problem.n_joints, K))
            c[moving] = np.asarray(x).reshape(len(moving), K) * self.polish_step
            return bump_trajectory(base, c)

        for make, stage_budget in ((warped, warp_budget), (bumped, budget - warp_budget)):
            if stage_budget <= 0:
                continue
            base = best[1]

            def costs(xs, make=make, base=base):
                # one line search's probes at once: in parallel with the evaluator's executor
                trajs = [make(base, x) for x in xs]
                made = [t for t in trajs if t is not None]
                done = iter(ev.map(made))
                out = []
                for traj in trajs:
                    if traj is None:        # a warp that turns time back: worse than any
                        out.append(refused)
                        continue
                    e = next(done)
                    if e.admissible and e.cost < best[0].cost:
                        best[:] = [e, traj]
                    out.append(e.cost)
                return out

            minimise(costs, np.zeros(len(moving) * K), stage_budget, step=self.polish_probe,
                     xtol=1e-2, ftol=1e-4)
        return best[1], best[0]


def bump_trajectory(trajectory: TimeDomainTrajectory, c: np.ndarray) -> TimeDomainTrajectory:
    """The trajectory plus, per joint j, sum_k c[j, k] sin^2(pi k tau) at its
    knots (values and slopes): smooth bumps that vanish with their slopes at
    both ends, so the end states stay exact; zero bumps give the trajectory
    itself."""
    sp = trajectory.spline
    tau = np.asarray(sp.tau, float)
    k = np.arange(1, c.shape[1] + 1)
    arg = np.pi * np.outer(tau, k)
    B = np.sin(arg) ** 2
    dB = 2.0 * np.pi * k * np.sin(arg) * np.cos(arg)
    return TimeDomainTrajectory(c1_cubic(tau, sp.values + B @ c.T, sp.slopes + dB @ c.T),
                                trajectory.duration)


def warp_trajectory(trajectory: TimeDomainTrajectory, a: np.ndarray):
    """Per joint j, the trajectory's joint j at warped scaled time
    w(tau) = tau + sum_k a[j, k] sin(pi k tau) / (pi k), sampled at its
    knots (values and slopes): the same path, its pulses moved earlier or
    later. w(0) = 0 and w(1) = 1 keep the end angles, the end slopes are
    kept as they are (the end speeds stay exact); zero warp gives the
    trajectory itself. None when w is not increasing (dw/dtau <= 0.05 at a
    knot): time would turn back."""
    sp = trajectory.spline
    tau = np.asarray(sp.tau, float)
    T = float(trajectory.duration)
    k = np.arange(1, a.shape[1] + 1)
    w = tau[:, None] + np.sin(np.pi * np.outer(tau, k)) @ (a / (np.pi * k)).T
    dw = 1.0 + np.cos(np.pi * np.outer(tau, k)) @ a.T
    values, slopes = sp.values.copy(), sp.slopes.copy()
    for j in range(a.shape[0]):
        if not np.any(a[j]):
            continue
        if np.any(dw[:, j] <= 0.05):
            return None
        s = trajectory.sample(np.clip(w[:, j], 0.0, 1.0) * T)
        values[1:-1, j] = s.q[1:-1, j]
        slopes[1:-1, j] = s.qd[1:-1, j] * T * dw[1:-1, j]
    return TimeDomainTrajectory(c1_cubic(tau, values, slopes), trajectory.duration)
