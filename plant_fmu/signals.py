"""Input signals for fmpy's ``simulate_fmu``.

A controller's output is held between its cycles (zero-order hold). fmpy reads
a repeated time point as a discontinuity (left value, then right value) and, in
Model Exchange, handles it as an input event, so the integrator never sees an
input change inside a step. Linearly interpolated inputs are changed by fmpy
only between solver steps, which makes the right-hand side depend on the
solver's step history; use a zero-order hold for anything sampled.

>>> import numpy as np
>>> s = zero_order_hold(np.array([0.0, 0.01]), {"servo_voltage[1]": np.array([1.0, 2.0])})
>>> s["time"].tolist(), s["servo_voltage[1]"].tolist()
([0.0, 0.01, 0.01, 0.02], [1.0, 1.0, 2.0, 2.0])
"""

from __future__ import annotations

import numpy as np

__all__ = ["zero_order_hold"]


def zero_order_hold(t: np.ndarray, columns: dict[str, np.ndarray], t_end: float | None = None):
    """Structured array for ``simulate_fmu(input=...)``: value k holds on
    [t[k], t[k+1]) (the last one until t_end, default one more period)."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 1 or np.any(np.diff(t) <= 0):
        raise ValueError("t must be a strictly increasing 1-D array")
    if t_end is None:
        t_end = t[-1] + (t[-1] - t[-2] if len(t) > 1 else 1.0)
    dtype = [("time", float)] + [
        (name, bool if np.asarray(v).dtype == bool else float) for name, v in columns.items()
    ]
    out = np.zeros(2 * len(t), dtype=dtype)
    edges = np.append(t, t_end)
    out["time"][0::2] = edges[:-1]
    out["time"][1::2] = edges[1:]
    for name, v in columns.items():
        v = np.broadcast_to(np.asarray(v), t.shape)
        out[name][0::2] = v
        out[name][1::2] = v
    return out
