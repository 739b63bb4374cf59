"""The world at the tool point for the impedance scenarios: the plant FMU
with its contact parameters (surface, pad, hanging mass - docs/plant_fmu.md)
kept through every reset, and the contact force sampled at the FMU's 1 ms
step (an impact spike lasts a few milliseconds; the 10 ms controller period
would miss its peak and short separations).

Plant truth, for the scenario metrics only: the controller never reads it.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from plant_fmu.plant import Plant
from v15base.errors import UserError

__all__ = ["ContactLog", "EnvironmentPlant"]

ENVIRONMENT_PARAMETERS = ("surface_enabled", "surface_height", "surface_stiffness",
                          "surface_damping", "pad_thickness", "pad_stiffness", "pad_damping",
                          "hanging_mass", "hanging_release_time")


class ContactLog:
    """Time (s) and vertical contact force (N) of the surface on the tool,
    one row per plant step."""

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        self._t: list[float] = []
        self._f: list[float] = []

    def append(self, t: float, f: float) -> None:
        self._t.append(t)
        self._f.append(f)

    @property
    def t(self) -> np.ndarray:
        return np.asarray(self._t)

    @property
    def force(self) -> np.ndarray:
        return np.asarray(self._f)


class EnvironmentPlant(Plant):
    """A Plant with fixed environment parameters and a 1 ms contact log.

    :param environment: FMU parameters of the world (names of
        ``ENVIRONMENT_PARAMETERS``), applied at every reset.
    :param substep_s: the steps a longer step is split into (the FMU's own).
    """

    def __init__(self, robot="v15", q_start: Sequence[float] | None = None,
                 environment: dict | None = None, substep_s: float = 0.001) -> None:
        env = dict(environment or {})
        unknown = [n for n in env if n not in ENVIRONMENT_PARAMETERS]
        if unknown:
            raise UserError(f"not an environment parameter of the plant: {', '.join(unknown)}")
        self.environment = env
        self.substep_s = float(substep_s)
        self.log = ContactLog()
        self._sample = None
        super().__init__(robot, q_start=q_start)

    def reset(self, q_start=None, qd_start=None, overrides=None) -> None:
        merged = dict(self.environment)
        merged.update(overrides or {})
        self._sample = None
        super().reset(q_start=q_start, qd_start=qd_start, overrides=merged)
        self.log.clear()

    def set_inputs(self, *args, **kwargs) -> None:
        self._sample = None
        super().set_inputs(*args, **kwargs)

    def set_state(self, snapshot) -> None:
        self._sample = None
        super().set_state(snapshot)

    def outputs(self):
        # one FMI read per state: the emulator, the runner and the log share it
        o = self._sample
        if o is None:
            o = self._sample = super().outputs()
        return o

    def step(self, dt: float) -> None:
        n = max(1, int(round(dt / self.substep_s)))
        h = dt / n
        for _ in range(n):
            self._sample = None
            super().step(h)
            o = self.outputs()
            self.log.append(o.t, float(o.contact_force[2]))
