"""Setpoint signals at the controller period for tests, the benchmark and the
command line: hold, step, ramp, and the sinewave of the original's first
planner (per joint a centre, amplitude, frequency and phase).

Each returns an (n, 3) array, row k the setpoint for cycle k at t_k = k T.

>>> sinewave([0, 0, 0], [0.1, 0, 0], [0.25, 1, 1], [0, 0, 0], n=3, period_ms=1000)[:, 0].round(3).tolist()
[0.0, 0.1, 0.0]
"""

from __future__ import annotations

import numpy as np

from v15base.errors import UserError

__all__ = ["hold", "ramp", "sinewave", "sinewave_at", "step"]


def _vec(name: str, v) -> np.ndarray:
    try:
        a = np.array(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise UserError(f"{name}: not numeric") from None
    if a.size == 1:
        a = np.full(3, float(a[0]))
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise UserError(f"{name}: expected 3 finite values (one per joint), got {v!r}")
    return a


def _cycles(n: int) -> np.ndarray:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise UserError(f"n = {n!r} cycles: must be a positive integer")
    return np.arange(n)


def _times(n: int, period_ms: int) -> np.ndarray:
    return _cycles(n) * (period_ms / 1000.0)


def hold(q, n: int) -> np.ndarray:
    """The posture q for n cycles."""
    return np.tile(_vec("q", q), (n, 1))


def step(q0, dq, n: int, at: int = 0) -> np.ndarray:
    """q0 until cycle ``at``, q0 + dq from then on."""
    out = hold(q0, n)
    out[at:] += _vec("dq", dq)
    return out


def ramp(q0, velocity, n: int, period_ms: int = 10, at: int = 0, until: int | None = None) -> np.ndarray:
    """q0, then moving at ``velocity`` (rad/s per joint) from cycle ``at`` to ``until``."""
    t = _times(n, period_ms)
    v = _vec("velocity", velocity)
    t0 = at * period_ms / 1000.0
    t1 = t[-1] if until is None else until * period_ms / 1000.0
    tau = np.clip(t, t0, t1) - t0
    return _vec("q0", q0) + tau[:, None] * v


def sinewave_at(centre, amplitude, frequency, phase, tau):
    """The sinewave and its speed at ``tau`` s after its start (a number, or
    an (n, 1) column of times for n rows): the one formula of the sinewave
    planner (controller.processes.cpu1.sinewave) and of :func:`sinewave`,

        q_j = centre_j + amplitude_j sin(2 pi frequency_j tau + phase_j),
        qd_j = amplitude_j 2 pi frequency_j cos(2 pi frequency_j tau + phase_j).
    """
    w = 2 * np.pi * frequency
    arg = w * tau + phase
    return centre + amplitude * np.sin(arg), amplitude * w * np.cos(arg)


def sinewave(centre, amplitude, frequency, phase, n: int, period_ms: int = 10) -> np.ndarray:
    """q_j(t) = centre_j + amplitude_j sin(2 pi frequency_j t + phase_j)."""
    c, a, f, p = (_vec(k, v) for k, v in (("centre", centre), ("amplitude", amplitude),
                                           ("frequency", frequency), ("phase", phase)))
    if np.any(f < 0):
        raise UserError(f"frequency {f.tolist()}: must be >= 0 Hz")
    # t_k in whole ms over 1000, as the planner's (t_ms - t_start) / 1000: the same bits
    tau = (_cycles(n) * int(period_ms))[:, None] / 1000.0
    q, _ = sinewave_at(c, a, f, p, tau)
    return q
