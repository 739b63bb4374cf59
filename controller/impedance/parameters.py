"""Parameters of the impedance law: the model's m, b, k per Cartesian axis
(x, y, z of the base frame), the controller period, the inner PI loop's
gains, the damping adaptation and the choices where impedance.md is open.

Defaults: m = 20 kg, k = 200 N/m (the vertical parameters of the
experiments) and b = 130 kg/s (about critically damped, impedance.md) on all
three axes.

:func:`parameters_with` applies ``NAME=VALUE`` settings (the CLI's
``--param``): ``m``, ``b``, ``k`` set all three axes, ``m_z``, ``b_x``, ...
one axis; ``adaptation`` (true/false), ``world_model`` (true/false, needs a
surface height) and the fields of
:class:`~controller.impedance.adaptation.AdaptationParameters`;
``command_velocity``, ``integrator``, ``K_P``, ``K_I``.

>>> p = parameters_with(ImpedanceParameters(), {"b": 500, "k_z": 300})
>>> p.b.tolist(), p.k.tolist()
([500.0, 500.0, 500.0], [200.0, 200.0, 300.0])
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from controller.impedance.adaptation import AdaptationParameters
from controller.impedance.model import INTEGRATORS, euler_stable
from controller.pi_law import PiGains
from v15base.errors import UserError

__all__ = ["AXES", "COMMAND_VELOCITY", "ImpedanceParameters", "PARAMETER_NAMES", "parameters_with",
           "parse_flag"]

AXES = ("x", "y", "z")
COMMAND_VELOCITY = ("zero", "difference")


def _axes(value) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()


@dataclass
class ImpedanceParameters:
    """:param m, b, k: per axis (kg, kg/s, N/m), 3 values or one.
    :param period: controller period (s); the inner PI loop's too.
    :param pi: inner PI loop gains (their period is set to ``period``).
    :param adaptation: damping adaptation (None: off).
    :param command_velocity: the cart's velocity: "zero" (the commanded
        position moves the cart, the damper acts on the mass's own velocity -
        a step command is a new rest position) or "difference" (the
        difference of successive commanded positions over the period - for
        following a moving path without the b v / k lag).
    :param integrator: "exact" or "euler" (:mod:`controller.impedance.model`).
    """

    m: np.ndarray = field(default_factory=lambda: np.full(3, 20.0))
    b: np.ndarray = field(default_factory=lambda: np.full(3, 130.0))
    k: np.ndarray = field(default_factory=lambda: np.full(3, 200.0))
    period: float = 0.010
    pi: PiGains = field(default_factory=PiGains)
    adaptation: AdaptationParameters | None = None
    command_velocity: str = "zero"
    integrator: str = "exact"

    M_RANGE = (0.1, 1e4)
    B_RANGE = (0.0, 1e5)
    K_RANGE = (0.0, 1e6)

    def validated(self) -> "ImpedanceParameters":
        """A checked copy (arrays of 3, the PI gains at this period); a
        UserError names the first bad value."""
        values = {}
        for name, (lo, hi) in (("m", self.M_RANGE), ("b", self.B_RANGE), ("k", self.K_RANGE)):
            try:
                v = _axes(getattr(self, name))
            except (TypeError, ValueError):
                raise UserError(f"impedance {name} = {getattr(self, name)!r}: expected 1 or 3 "
                                "numbers") from None
            if not np.all(np.isfinite(v)) or np.any(v < lo) or np.any(v > hi):
                raise UserError(f"impedance {name} = {v.tolist()} is outside [{lo:g}, {hi:g}]")
            values[name] = v
        try:
            period = float(self.period)
        except (TypeError, ValueError):
            raise UserError(f"impedance period = {self.period!r} is not a number") from None
        if not isinstance(self.pi, PiGains):
            raise UserError(f"impedance pi: expected PiGains, got {type(self.pi).__name__}")
        pi = replace(self.pi, period=period).validated()
        adaptation = None
        if self.adaptation is not None:
            if not isinstance(self.adaptation, AdaptationParameters):
                raise UserError("impedance adaptation: expected AdaptationParameters or None")
            adaptation = self.adaptation.validated()
        if self.command_velocity not in COMMAND_VELOCITY:
            raise UserError(f"impedance command_velocity = {self.command_velocity!r}: expected "
                            f"one of {', '.join(COMMAND_VELOCITY)}")
        if self.integrator not in INTEGRATORS:
            raise UserError(f"impedance integrator = {self.integrator!r}: expected one of "
                            f"{', '.join(INTEGRATORS)}")
        if self.integrator == "euler":
            b_top = values["b"].copy()
            if adaptation is not None:
                b_top = np.maximum(b_top, max(adaptation.b_raise, adaptation.b_hold))
            for i in range(3):
                if not euler_stable(values["m"][i], b_top[i], values["k"][i], period):
                    raise UserError(
                        f"impedance integrator 'euler': axis {AXES[i]} with m = "
                        f"{values['m'][i]:g}, b = {b_top[i]:g}, k = {values['k'][i]:g} at "
                        f"{period * 1000:g} ms rings or diverges; use integrator 'exact'")
        return ImpedanceParameters(values["m"], values["b"], values["k"], period, pi, adaptation,
                                   self.command_velocity, self.integrator)

    def as_dict(self) -> dict:
        """Plain values (for JSON and the recording)."""
        a = self.adaptation
        return {"m": self.m.tolist(), "b": self.b.tolist(), "k": self.k.tolist(),
                "period": self.period, "K_P": np.asarray(self.pi.K_P).tolist(),
                "K_I": np.asarray(self.pi.K_I).tolist(),
                "adaptation": None if a is None
                else {f.name: getattr(a, f.name) for f in fields(a)},
                "command_velocity": self.command_velocity, "integrator": self.integrator}


_AXIS_NAMES = tuple(f"{p}_{a}" for p in "mbk" for a in AXES)
_ADAPT_NAMES = tuple(f.name for f in fields(AdaptationParameters))
PARAMETER_NAMES = ("m", "b", "k") + _AXIS_NAMES + ("adaptation", "world_model") + _ADAPT_NAMES \
    + ("command_velocity", "integrator", "K_P", "K_I")


def _number(name: str, value) -> float:
    if isinstance(value, bool):
        raise UserError(f"{name} = {value!r}: expected a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise UserError(f"{name} = {value!r}: expected a number") from None
    if not math.isfinite(v):
        raise UserError(f"{name} = {value!r}: expected a finite number")
    return v


def parse_flag(name: str, value) -> bool:
    """true / false from a bool or its usual spellings; UserError otherwise."""
    if isinstance(value, bool):
        return value
    s = str(value).strip().lower()
    if s in ("1", "true", "yes", "on"):
        return True
    if s in ("0", "false", "no", "off"):
        return False
    raise UserError(f"{name} = {value!r}: expected true or false")


def parameters_with(base: ImpedanceParameters, settings: dict) -> ImpedanceParameters:
    """``base`` with NAME=VALUE settings applied and validated (see the module
    text); an unknown name or a bad value is a UserError naming it."""
    unknown = [n for n in settings if n not in PARAMETER_NAMES]
    if unknown:
        raise UserError(f"unknown impedance parameter {unknown[0]!r}; known: "
                        f"{', '.join(PARAMETER_NAMES)}")
    m, b, k = _axes(base.m), _axes(base.b), _axes(base.k)
    arrays = {"m": m, "b": b, "k": k}
    adapt = base.adaptation
    adapt_values = {}
    adapt_on = adapt is not None
    world = None
    pi = base.pi
    other = {}
    for name, value in settings.items():
        if name in arrays:
            arrays[name][:] = _number(name, value)
        elif name in _AXIS_NAMES:
            arrays[name[0]][AXES.index(name[2])] = _number(name, value)
        elif name == "adaptation":
            adapt_on = parse_flag(name, value)
        elif name == "world_model":
            world = parse_flag(name, value)
        elif name in _ADAPT_NAMES:
            adapt_values[name] = None if name == "surface_height" and value is None \
                else _number(name, value)
        elif name in ("K_P", "K_I"):
            pi = replace(pi, **{name: _number(name, value)})
        else:
            other[name] = str(value)
    if adapt_values or world:
        adapt_on = adapt_on or "adaptation" not in settings
    adaptation = None
    if adapt_on:
        adaptation = replace(adapt or AdaptationParameters(), **adapt_values)
        if world is False:
            adaptation = replace(adaptation, surface_height=None)
        elif world and adaptation.surface_height is None:
            raise UserError("world_model = true needs surface_height (the known surface, m)")
    elif adapt_values:
        raise UserError("adaptation settings given with adaptation = false")
    p = replace(base, m=m, b=b, k=k, pi=pi, adaptation=adaptation, **other)
    return p.validated()
