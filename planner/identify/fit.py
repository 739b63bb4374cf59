"""The fit: friction of the three drives and link 3's mass and mass centre
from the measured currents and motion.

Per joint j and RTI-600 sample k, the motor shaft's torque balance
(plant.md, "Drives")::

    K_m i_j = J_a,j dw_j/dt + [T^T tau(q, qd, qdd)]_j + tau_mu,j sgn w_j
              + K_f,j w_j + K_f2,j w_j^2 sgn w_j

with i the current monitor, w the tachometer's motor speed, q the encoders'
joint angles, qd = T w and qdd = T dw/dt (T the motor-to-joint matrix), and
tau the mechanism's inverse dynamics (pinocchio's joint torque regressor: tau
= Y(q, qd, qdd) pi, linear in every link's ten inertial parameters). Links 1
and 2, the rotor inertias and K_m are the nominal model's (taken as known,
as the original did); link 3's parameters are those of mass m and mass centre
(c_x, nominal c_y, c_z) with the nominal inertia about the mass centre.

- **Linear** in the friction figures and, through the regressor, in m and
  m c_x (the m c_x^2 of the parallel-axis theorem aside): the first solution
  is linear least squares; Gauss-Newton on (friction, m, c_x) then refines it
  (a few steps; the friction part stays linear); the equations are then
  built again with the estimate and solved once more.
- **The acceleration a sample sees**: the sample ends a period in which the
  D/A voltage was held and the velocity servo settled within milliseconds;
  dw/dt is that first-order system's at the period's end
  (:func:`end_of_period_acceleration`), not the period's mean.
- **Stiction**: a stuck motor's friction is anything within +-tau_mu, so a
  joint's equation is used only where its motor slides, its speed beyond
  ``W_MIN`` (about 20 tachometer steps, far beyond the 0.01 rad/s stiction
  band) with one sign at this sample and the one before; samples where the
  amplifier reached its limit within the period are left out (decided on
  smoothed signals with a margin, so that noise does not select).
- **Quantisation and noise**: the readings are the middles of their codes;
  the equations of each joint are weighted by the inverse of that joint's
  residual spread, and large residuals are down-weighted with Huber's
  weights.
- **Standard errors**: the residuals of neighbouring samples are correlated
  (the servo's transients), so the covariance is the
  heteroscedasticity- and autocorrelation-consistent one (Newey-West, lag
  ``HAC_LAG`` samples, within each run and joint) or the cluster-robust one
  (each move of a joint a cluster), whichever is larger per parameter; to it
  adds a floor of ``MODEL_REL`` of the estimate (``COM_FLOOR_M`` for the
  mass centre) for what the residuals cannot show (the fit's model of a
  period, the data the amplifier's limit leaves at high speed: on drawn
  truths the estimates were off by up to 1.2 % in a viscous figure and
  0.3 % in the mass while the statistical errors were a third of that).
  95 % intervals are estimate +- 1.96 standard errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from robot_model.parameters import inertia_matrix, load_robot
from robot_model.pinocchio_model import build_model
from v15base.errors import UserError

__all__ = ["FRICTION_KEYS", "FitResult", "fit_measured", "predicted_residuals"]

FRICTION_KEYS = ("tau_mu", "K_f", "K_f2")
W_MIN = 4.0          # rad/s motor speed: the joint's motor slides
HAC_LAG = 25         # samples (250 ms at 10 ms)
GAP = 5              # samples: a longer gap between equations starts the next move (cluster)
W_MOVING = 0.5       # rad/s: a motor this fast is in the servo's hands, not stuck
CLIP_MARGIN_A = 1.5  # A below the amplifier's limit
HUBER_K = 2.5        # residual spreads
MODEL_REL = 5.0e-3   # systematic floor of every standard error, relative to the estimate
COM_FLOOR_M = 1.0e-4  # ... and of the mass centre's, absolute (it may be near 0)
Z95 = 1.959963984540054


@dataclass
class FitResult:
    """Estimates (friction (3, 3) rows tau_mu, K_f, K_f2 per joint; mass_3;
    com_3 along link 3) with standard errors, the residual per current
    monitor, how many equations each joint contributed."""

    tau_mu: np.ndarray
    K_f: np.ndarray
    K_f2: np.ndarray
    mass_3: float
    com_3: float
    stderr: dict
    residual_rms_A: np.ndarray
    equations: np.ndarray                # per joint
    iterations: int
    covariance: np.ndarray = field(repr=False, default=None)
    names: tuple[str, ...] = ()
    before_rms_A: np.ndarray | None = None   # the nominal model's residual, same equations
    # per equation: run, sample, joint, measured current, the nominal model's
    # and the fitted model's current (A) - for the figures
    samples: dict = field(default_factory=dict, repr=False)

    def parameters(self) -> dict:
        return {"tau_mu": self.tau_mu.tolist(), "K_f": self.K_f.tolist(),
                "K_f2": self.K_f2.tolist(), "mass_3": float(self.mass_3),
                "com_3": float(self.com_3)}

    def interval(self, key: str):
        v = np.asarray(self.parameters()[key], float)
        s = np.asarray(self.stderr[key], float)
        return v - Z95 * s, v + Z95 * s


class _Arm:
    """The known part of the model: pinocchio arm of the nominal robot."""

    def __init__(self, robot) -> None:
        self.pin = pin
        self.robot = robot
        self.model = build_model(robot)
        self.data = self.model.createData()
        self.T = np.asarray(robot.drives.motor_to_joint, float)
        self.K_m = np.asarray(robot.drives.K_m, float)
        self.J_a = np.asarray(robot.drives.J_a, float)
        links = robot.links
        self.pi12 = np.concatenate([self.model.inertias[j + 1].toDynamicParameters()
                                    for j in range(2)])
        self.com3 = np.asarray(links.com[2], float)

        self.I3 = inertia_matrix(links.inertia[2])
        self.mass3 = float(links.mass[2])
        self.servo_gain = _servo_gain(robot)
        self.i_max = float(robot.drives.i_max)

    def pi3(self, m: float, cx: float) -> np.ndarray:
        c = self.com3.copy()
        c[0] = cx
        return self.pin.Inertia(float(m), c, self.I3).toDynamicParameters()

    def regressors(self, q, qd, qdd) -> np.ndarray:
        """(n, 3, 30) motor-side regressors T^T Y."""
        n = len(q)
        out = np.empty((n, 3, 30))
        for k in range(n):
            Y = self.pin.computeJointTorqueRegressor(self.model, self.data, q[k], qd[k], qdd[k])
            out[k] = self.T.T @ Y
        return out


def _servo_gain(robot) -> np.ndarray:
    """d(K_m i)/d(omega) of the velocity servo (N m s/rad per joint): the
    amplifier card's K_SF K_P K_tach through the motor constant."""
    a = robot.amplifier
    return np.asarray(robot.drives.K_m, float) * a.K_SF * a.K_P * a.K_tach


def end_of_period_acceleration(Mm: np.ndarray, D: np.ndarray, d_omega: np.ndarray,
                               h: float, load_rate: np.ndarray | None = None) -> np.ndarray:
    """Motor acceleration at the end of a period from the speed change over
    it, for the velocity servo: within the period the D/A voltage is held,
    so Mm dw/dt = K_m K_SF K_P (v - K_tach w) - load(t), a first-order system
    (dw/dt = -A w + b(t), A = Mm^-1 D) settling in a few milliseconds. With
    the load changing at a constant rate L' over the period (gravity as the
    arm turns):

        dw/dt(h) = g(A) d_omega - (I - h g(A)) D^-1 L',   g(A) = A (e^{Ah} - I)^-1

    The sampled current (read at the end of the period) carries only that
    much of the inertial torque, not d_omega / h.

    >>> a = end_of_period_acceleration(np.array([[2e-3]]), np.array([0.7]),
    ...                                np.array([1.0]), 0.01)
    >>> lam = 0.7 / 2e-3                        # 350 /s: settled in 3 ms
    >>> bool(abs(a[0] - lam / np.expm1(lam * 0.01)) < 1e-9), round(float(a[0]), 1)
    (True, 10.9)
    """
    d = np.sqrt(D)
    S = (d[:, None] * np.linalg.inv(Mm)) * d[None, :]
    lam, V = np.linalg.eigh(0.5 * (S + S.T))
    g = lam / np.expm1(lam * h)
    Gs = (V * g) @ V.T                       # g(A) = D^-1/2 Gs D^1/2
    acc = (Gs @ (d * d_omega)) / d
    if load_rate is not None:
        u = -np.asarray(load_rate, float) / D
        acc += u - h * (Gs @ (d * u)) / d
    return acc


def _smoothed(x: np.ndarray, half: int = 4) -> np.ndarray:
    """Centred moving mean over 2 half + 1 samples (shorter at the ends)."""
    c = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x]), axis=0)
    n = len(x)
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    return (c[hi] - c[lo]) / (hi - lo)[:, None]


def _sliding(omega: np.ndarray, on: np.ndarray, current: np.ndarray, i_max: float,
             amp_per_rad_s: np.ndarray) -> np.ndarray:
    """(n, 3) True where the motor slides beyond W_MIN with one sign at this
    sample and the one before, servo power on, and the amplifier off its
    current limit over the whole period before the sample (there the servo's
    gain is gone and the period is not the first-order system of
    :func:`end_of_period_acceleration`). The current at the start of a period
    is the one sampled at its end plus K_SF K_P K_tach times the speed gained
    in it (the D/A voltage is held)."""
    pos = omega > W_MIN
    neg = omega < -W_MIN
    ok = np.zeros_like(pos)
    ok[1:] = (pos[1:] & pos[:-1]) | (neg[1:] & neg[:-1])
    ok &= on[:, None]
    # decided on smoothed signals with a margin, so that a sample's own noise
    # does not decide whether it is kept (that would bias the fit)
    w_s, i_s = _smoothed(omega), _smoothed(current)
    start = i_s.copy()
    start[1:] += amp_per_rad_s * np.diff(w_s, axis=0)
    limit = i_max - CLIP_MARGIN_A
    clipped = ((np.abs(i_s) >= limit) | (np.abs(start) >= limit)).any(axis=1)
    ok[clipped] = False
    return ok


@dataclass
class _Equations:
    lhs: np.ndarray          # K_m i - J_a dw - known part of T^T tau   (N,)
    Y3: np.ndarray           # (N, 10) link 3's motor-side regressor rows
    phi: np.ndarray          # (N, 9) friction regressors in their joint's columns
    joint: np.ndarray        # (N,)
    group: np.ndarray        # (N,) run * 3 + joint (for the correlation)
    K_m: np.ndarray          # (N,) to turn torque into current
    run: np.ndarray          # (N,) run index
    sample: np.ndarray       # (N,) sample index in its run


def _accelerations(arm: "_Arm", run, m3: float, c3: float, friction: np.ndarray) -> np.ndarray:
    """(n, 3) end-of-period motor accelerations of a run (stuck motors: 0),
    :func:`end_of_period_acceleration` for every sample, batched by the set
    of motors moving."""
    pin = arm.pin
    model = arm.model.copy() if hasattr(arm.model, "copy") else arm.model
    c = arm.com3.copy()
    c[0] = c3
    model.inertias[3] = pin.Inertia(float(m3), c, arm.I3)
    data = model.createData()
    n = len(run)
    acc = np.zeros((n, 3))
    if n < 2:
        return acc
    w = run.omega
    moving = (np.abs(w[1:]) > W_MOVING) | (np.abs(w[:-1]) > W_MOVING)
    moving &= run.servo_on[1:, None]
    ks = np.flatnonzero(moving.any(axis=1)) + 1
    if not len(ks):
        return acc
    M = np.array([pin.crba(model, data, run.q[k]) for k in ks])
    M = np.triu(M) + np.swapaxes(np.triu(M, 1), 1, 2)
    T = arm.T
    Mm = np.einsum("ai,nab,bj->nij", T, M, T) + np.diag(arm.J_a)
    # the load's change over a period: gravity on the motor shafts as the arm turns
    grav = np.array([pin.computeGeneralizedGravity(model, data, q) for q in run.q]) @ T
    h = np.diff(run.t)[ks - 1]
    rate = (grav[ks] - grav[ks - 1]) / h[:, None]
    D = arm.servo_gain + friction[:, 1] + 2.0 * friction[:, 2] * np.abs(w[ks])
    dw = w[ks] - w[ks - 1]
    masks = moving[ks - 1]
    for mask in np.unique(masks, axis=0):
        rows = np.flatnonzero((masks == mask).all(axis=1))
        idx = np.flatnonzero(mask)
        sub = np.ix_(rows, idx, idx)
        d = np.sqrt(D[np.ix_(rows, idx)])                       # (r, m)
        S = d[:, :, None] * np.linalg.inv(Mm[sub]) * d[:, None, :]
        lam, V = np.linalg.eigh(0.5 * (S + np.swapaxes(S, 1, 2)))
        g = lam / np.expm1(lam * h[rows, None])
        Gs = np.einsum("rik,rk,rjk->rij", V, g, V)
        a = np.einsum("rij,rj->ri", Gs, d * dw[np.ix_(rows, idx)]) / d
        u = -rate[np.ix_(rows, idx)] / D[np.ix_(rows, idx)]
        a += u - h[rows, None] * np.einsum("rij,rj->ri", Gs, d * u) / d
        acc[ks[rows][:, None], idx[None, :]] = a
    return acc


def _equations(arm: "_Arm", runs, m3: float, c3: float, friction: np.ndarray) -> _Equations:
    lhs, Y3, phi, joint, group, km, run_i, sample = [], [], [], [], [], [], [], []
    for r, run in enumerate(runs):
        if len(run) < 3:
            continue
        ok = _sliding(run.omega, run.servo_on, run.current, arm.i_max,
                      arm.servo_gain / arm.K_m)
        rows = np.flatnonzero(ok.any(axis=1))
        if not len(rows):
            continue
        wd = _accelerations(arm, run, m3, c3, friction)
        w = run.omega
        qd = w[rows] @ arm.T.T
        qdd = wd[rows] @ arm.T.T
        Ym = arm.regressors(run.q[rows], qd, qdd)
        for j in range(3):
            sel = ok[rows, j]
            if not sel.any():
                continue
            k = rows[sel]
            Yj = Ym[sel, j, :]
            known = Yj[:, :20] @ arm.pi12
            lhs.append(arm.K_m[j] * run.current[k, j] - arm.J_a[j] * wd[k, j] - known)
            Y3.append(Yj[:, 20:])
            s = np.sign(w[k, j])
            f = np.zeros((len(k), 9))
            f[:, 3 * j] = s
            f[:, 3 * j + 1] = w[k, j]
            f[:, 3 * j + 2] = w[k, j] ** 2 * s
            phi.append(f)
            joint.append(np.full(len(k), j))
            group.append(np.full(len(k), 3 * r + j))
            km.append(np.full(len(k), arm.K_m[j]))
            run_i.append(np.full(len(k), r))
            sample.append(k)
    if not lhs:
        raise UserError("no sample in which a motor slides: nothing to fit (the recordings "
                        "hold no motion)")
    return _Equations(np.concatenate(lhs), np.vstack(Y3), np.vstack(phi),
                      np.concatenate(joint), np.concatenate(group), np.concatenate(km),
                      np.concatenate(run_i), np.concatenate(sample))


def _clusters(eq: "_Equations") -> np.ndarray:
    """Cluster id per equation: one move of one joint (a run of consecutive
    samples of one joint's equations; a gap of more than GAP samples starts
    the next)."""
    new = np.ones(len(eq.lhs), bool)
    new[1:] = (eq.group[1:] != eq.group[:-1]) | (np.diff(eq.sample) > GAP)
    return np.cumsum(new)


def _cluster_meat(X: np.ndarray, e: np.ndarray, cluster: np.ndarray) -> np.ndarray:
    G = np.zeros((cluster.max() + 1, X.shape[1]))
    np.add.at(G, cluster, X * e[:, None])
    return G.T @ G


def _hac(X: np.ndarray, e: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Newey-West 'meat' sum over groups of consecutive equations."""
    p = X.shape[1]
    S = np.zeros((p, p))
    for g in np.unique(group):
        G = X[group == g] * e[group == g, None]
        S += G.T @ G
        for lag in range(1, min(HAC_LAG, len(G) - 1) + 1):
            w = 1.0 - lag / (HAC_LAG + 1.0)
            C = G[lag:].T @ G[:-lag]
            S += w * (C + C.T)
    return S


def _solve(eq: _Equations, arm: "_Arm", m: float, cx: float, theta_f: np.ndarray,
           iterations: int):
    """Gauss-Newton on (friction, m, c_x) from the given start (the first step
    is the linear least-squares solution), per-joint and Huber weights."""

    def parts(m, cx):
        eps = 1e-4
        base = eq.Y3 @ arm.pi3(m, cx)
        d_m = eq.Y3 @ (arm.pi3(1.0, cx) - arm.pi3(0.0, cx))
        d_c = eq.Y3 @ ((arm.pi3(m, cx + eps) - arm.pi3(m, cx - eps)) / (2 * eps))
        return base, d_m, d_c

    theta_f = theta_f.copy()
    weights = np.ones(len(eq.lhs))
    n_iter = 0
    for n_iter in range(1, iterations + 1):
        base, d_m, d_c = parts(m, cx)
        r0 = eq.lhs - base - eq.phi @ theta_f
        if n_iter > 1:
            for j in range(3):
                sel = eq.joint == j
                s = 1.4826 * np.median(np.abs(r0[sel] - np.median(r0[sel]))) + 1e-12
                u = np.abs(r0[sel]) / (HUBER_K * s)
                weights[sel] = np.minimum(1.0, 1.0 / np.maximum(u, 1e-12)) / s
        X = np.column_stack([eq.phi, d_m, d_c])
        Xw = X * weights[:, None]
        scale = np.sqrt((Xw ** 2).sum(axis=0)) + 1e-30
        step, *_ = np.linalg.lstsq(Xw / scale, r0 * weights, rcond=None)
        step /= scale
        theta_f += step[:9]
        m += step[9]
        cx += step[10]
        if n_iter > 2 and abs(step[9]) < 1e-6 * max(1.0, abs(m)) and abs(step[10]) < 1e-9:
            break
    base, d_m, d_c = parts(m, cx)
    e = eq.lhs - base - eq.phi @ theta_f
    X = np.column_stack([eq.phi, d_m, d_c])
    return m, cx, theta_f, e, X, weights, n_iter


def fit_measured(runs, robot="v15", iterations: int = 8, passes: int = 2) -> FitResult:
    """Fit the runs (:class:`planner.identify.measured.Measured`) with the
    known part of the model from ``robot`` (the nominal one by default).
    ``passes``: the end-of-period accelerations depend on link 3's inertia
    and the friction slope, so the equations are rebuilt with the estimate
    and solved again."""
    robot = load_robot(robot) if isinstance(robot, str) else robot
    arm = _Arm(robot)
    m, cx = arm.mass3, float(arm.com3[0])
    nominal_f = np.column_stack(robot.friction.active())       # (3, 3) rows per joint
    theta = nominal_f.copy()
    before_rms = None
    n_iter = 0
    for p in range(passes):
        eq = _equations(arm, runs, m, cx, theta)
        counts = np.bincount(eq.joint, minlength=3)
        for j in range(3):
            if counts[j] < 30:
                raise UserError(f"joint {j + 1}: {counts[j]} samples with its motor sliding; "
                                "at least 30 needed (add an excitation that moves it)")
        if before_rms is None:
            before = eq.lhs - eq.Y3 @ arm.pi3(m, cx) - eq.phi @ nominal_f.reshape(-1)
            before_eq = eq
            before_rms = np.array([np.sqrt(np.mean((before[eq.joint == j] / arm.K_m[j]) ** 2))
                                   for j in range(3)])
        m, cx, theta_f, e, X, weights, it = _solve(eq, arm, m, cx, theta.reshape(-1), iterations)
        n_iter += it
        theta = theta_f.reshape(3, 3)
    Xw, ew = X * weights[:, None], e * weights
    scale = np.sqrt((Xw ** 2).sum(axis=0)) + 1e-30
    Xs = Xw / scale
    bread = np.linalg.pinv(Xs.T @ Xs)
    n, p = Xs.shape
    # the larger of the two robust covariances, element by element on the diagonal
    hac = bread @ _hac(Xs, ew, eq.group) @ bread * n / max(1, n - p)
    cl = _clusters(eq)
    nc = int(cl.max())
    clu = bread @ _cluster_meat(Xs, ew, cl) @ bread * (nc / max(1, nc - 1)) * (n - 1) / max(1, n - p)
    var = np.maximum(np.diag(hac), np.diag(clu))
    d = np.sqrt(var / np.maximum(np.diag(clu), 1e-300))
    cov = clu * np.outer(d, d)          # the cluster correlations, the larger variances
    cov = cov / np.outer(scale, scale)
    estimate = np.concatenate([theta.reshape(-1), [m, cx]])
    floor = MODEL_REL * np.abs(estimate)
    floor[10] = COM_FLOOR_M
    se = np.sqrt(np.maximum(np.diag(cov), 0.0) + floor ** 2)
    fse = se[:9].reshape(3, 3)
    resid = np.array([np.sqrt(np.mean((e[eq.joint == j] / arm.K_m[j]) ** 2)) for j in range(3)])
    stderr = {"tau_mu": fse[:, 0].tolist(), "K_f": fse[:, 1].tolist(), "K_f2": fse[:, 2].tolist(),
              "mass_3": float(se[9]), "com_3": float(se[10])}
    measured = np.array([runs[r].current[k, j] for r, k, j in zip(eq.run, eq.sample, eq.joint)])
    same = len(before_eq.lhs) == len(eq.lhs)
    samples = {"run": eq.run, "sample": eq.sample, "joint": eq.joint, "current_A": measured,
               "model_after_A": measured - e / arm.K_m[eq.joint],
               "model_before_A": (measured - before / arm.K_m[eq.joint]) if same
               else np.full(len(measured), np.nan)}
    return FitResult(theta[:, 0].copy(), theta[:, 1].copy(), theta[:, 2].copy(), float(m),
                     float(cx), stderr, resid, counts, n_iter, cov,
                     tuple(getattr(r, "name", "") for r in runs), before_rms, samples)


def predicted_residuals(fit: FitResult, run, robot="v15") -> tuple[list[np.ndarray], dict]:
    """The fitted model's residual (A, measured minus model current) on a run
    it was not fitted to, per current monitor, on the equations the fit
    would have used (the same selection of sliding samples); and, for the
    figures, the samples as :attr:`FitResult.samples` has them (one run)."""
    robot = load_robot(robot) if isinstance(robot, str) else robot
    arm = _Arm(robot)
    theta = np.column_stack([fit.tau_mu, fit.K_f, fit.K_f2])
    try:
        eq = _equations(arm, [run], fit.mass_3, fit.com_3, theta)
    except UserError:
        return [np.zeros(0)] * 3, {}
    e = (eq.lhs - eq.Y3 @ arm.pi3(fit.mass_3, fit.com_3) - eq.phi @ theta.reshape(-1)) / eq.K_m
    measured = run.current[eq.sample, eq.joint]
    samples = {"run": eq.run, "sample": eq.sample, "joint": eq.joint, "current_A": measured,
               "model_after_A": measured - e}
    return [e[eq.joint == j] for j in range(3)], samples
