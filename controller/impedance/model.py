"""The reference model of impedance control: per Cartesian axis a mass m
tied by a spring k and a damper b to a cart; the commanded position x_c and
velocity v_c move the cart, the sensed force F acts on the mass:

    m a = F + k (x_c - x) + b (v_c - v)

One step per controller period with F, x_c and v_c held over the period.
``integrator="exact"`` (default) uses the exact discretisation of that held
input (matrix exponential): unconditionally stable and free of frequency and
damping error for any m, b, k, which matters because damping adaptation
raises b to 3000 kg/s, where b dt / m = 1.5 with m = 20 kg at 10 ms and an
Euler step rings (1 < b dt / m < 2) or diverges (> 2). ``integrator="euler"``
is the semi-implicit Euler step (velocity first, then position with the new
velocity), as a fixed-point controller of the period would compute it; it
is refused where it is not stable.

>>> model = ImpedanceModel(m=[20.0] * 3, b=[130.0] * 3, k=[200.0] * 3)
>>> model.reset([0.0, 0.0, 0.0])
>>> for _ in range(3000):
...     x = model.step([0.0, 0.0, 25.0], [0.0] * 3, [0.0] * 3, 0.01)
>>> round(float(x[2]), 4)            # F / k
0.125
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.linalg import expm

from v15base.errors import UserError

__all__ = ["INTEGRATORS", "ImpedanceModel", "discretise", "euler_stable"]

INTEGRATORS = ("exact", "euler")


def discretise(m: float, b: float, k: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of s = [x, v] with the input u = F + k x_c + b v_c held for dt:
    s+ = Ad s + Bd u (exact)."""
    M = np.zeros((3, 3))
    M[0, 1] = 1.0
    M[1, 0], M[1, 1], M[1, 2] = -k / m, -b / m, 1.0 / m
    E = expm(M * dt)
    return E[:2, :2], E[:2, 2]


def euler_stable(m: float, b: float, k: float, dt: float) -> bool:
    """Semi-implicit Euler of the model is stable and does not ring: both
    eigenvalues of its step matrix inside the unit circle with a positive
    real part (det = 1 - b dt/m > 0, trace > 0 ...)."""
    tr = 2.0 - b * dt / m - k * dt * dt / m
    det = 1.0 - b * dt / m
    return det > 0.0 and tr > 0.0 and abs(tr) < 1.0 + det


class ImpedanceModel:
    """Three independent mass-spring-damper axes (x, y, z of the base frame).

    :param m, b, k: per axis (kg, kg/s, N/m), three values or one for all.
    :param integrator: "exact" or "euler" (see the module text).
    """

    def __init__(self, m, b, k, integrator: str = "exact") -> None:
        if integrator not in INTEGRATORS:
            raise UserError(f"integrator {integrator!r}: expected one of {', '.join(INTEGRATORS)}")
        self.integrator = integrator
        self.set_parameters(m, b, k)
        self.x = np.zeros(3)
        self.v = np.zeros(3)
        self._cache: dict[tuple, tuple] = {}

    def set_parameters(self, m, b, k) -> None:
        """New m, b, k (state kept: the model's position and velocity do not jump)."""
        self.m, self.b, self.k = (np.broadcast_to(np.asarray(v, float), (3,)).copy()
                                  for v in (m, b, k))

    def reset(self, x0: Sequence[float], v0: Sequence[float] | None = None) -> None:
        """Put the mass at x0 (moving at v0, default at rest)."""
        self.x = np.array(x0, dtype=float)
        self.v = np.zeros(3) if v0 is None else np.array(v0, dtype=float)

    def _exact(self, m: float, b: float, k: float, dt: float):
        key = (m, b, k, dt)
        c = self._cache.get(key)
        if c is None:
            if len(self._cache) > 64:        # damping adaptation makes many b values
                self._cache.clear()
            c = self._cache[key] = discretise(m, b, k, dt)
        return c

    def step(self, force, x_cart, v_cart, dt: float, b=None) -> np.ndarray:
        """Advance one period; returns the model position x (a copy).

        :param force: sensed force (N, base frame).
        :param x_cart, v_cart: commanded position (m) and velocity (m/s).
        :param b: damping to use this step (default: the model's b).
        """
        F = np.asarray(force, float)
        xc = np.asarray(x_cart, float)
        vc = np.asarray(v_cart, float)
        bb = self.b if b is None else np.broadcast_to(np.asarray(b, float), (3,))
        for i in range(3):
            m, bi, k = float(self.m[i]), float(bb[i]), float(self.k[i])
            u = float(F[i]) + k * float(xc[i]) + bi * float(vc[i])
            x, v = float(self.x[i]), float(self.v[i])
            if self.integrator == "exact":
                Ad, Bd = self._exact(m, bi, k, dt)
                self.x[i] = Ad[0, 0] * x + Ad[0, 1] * v + Bd[0] * u
                self.v[i] = Ad[1, 0] * x + Ad[1, 1] * v + Bd[1] * u
            else:
                v = v + dt * (u - k * x - bi * v) / m
                self.v[i] = v
                self.x[i] = x + dt * v
        return self.x.copy()
