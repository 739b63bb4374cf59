"""The controller law interface of CPU_2: what the control cycle runs every
period, and what the planner's closed-loop energy model calls directly.

A law turns (setpoint, measured joint angles) into servo driver counts, one
integer per joint driver, already clipped. It holds its own state (integrals,
filters, an impedance model) and nothing else: it never touches registers,
never waits, and takes any further sensor data (a wrench) from collaborators
handed to it at construction.

Laws are made by name through a small registry, so the switch controller task
and the operator interface can select them; a later law registers itself with
:func:`register_law`. :func:`law_parameters` turns ``NAME: value`` settings
(the command line's ``--param``, a request over Zenoh) into a law's checked
parameters; an unknown name or a bad value is a UserError naming it.

A law may name the CPU_0 devices it reads (``devices``, e.g. the impedance
law's ``("force",)``): the CPU_2 process opens them before the switch to it
and closes them after the switch away.

>>> law_parameters("pi", period_s=0.01, settings={"K_P": 4000}).K_P.tolist()
[4000.0, 4000.0, 4000.0]
>>> from controller.law_protocol import HoldState
>>> law = make_law("pi", "v15")
>>> law.reset(HoldState(q=[0.0, 0.0, 0.0], servo_counts=[0, 0, 0]))
>>> law.update([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]).tolist()
[0, 0, 0]
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable

from controller.law_protocol import ControllerLaw
from controller.pi_law import PiGains, PiLaw
from v15base.errors import UserError

__all__ = ["check_law", "law_devices", "law_names", "law_parameters", "make_law", "register_law"]


_FACTORIES: dict[str, Callable[..., ControllerLaw]] = {}
_PARAMETERS: dict[str, Callable[..., Any]] = {}


def register_law(name: str, factory: Callable[..., ControllerLaw],
                 parameters: Callable[..., Any] | None = None) -> None:
    """Make ``factory(robot, parameters=None)`` selectable as ``name``;
    ``parameters(period_s, settings, base)`` builds its checked parameters
    from ``NAME: value`` settings (on top of ``base``, or the defaults)."""
    _FACTORIES[name] = factory
    if parameters is not None:
        _PARAMETERS[name] = parameters


def law_names() -> list[str]:
    return sorted(_FACTORIES)


def make_law(name: str, robot="v15", parameters: Any = None) -> ControllerLaw:
    """A new law instance by name for a robot (name of robots.toml or Robot)."""
    if name not in _FACTORIES:
        raise UserError(f"unknown controller {name!r}; known: {', '.join(law_names())}")
    return _FACTORIES[name](robot, parameters)


def law_parameters(name: str, period_s: float = 0.010, settings: dict | None = None,
                   base: Any = None) -> Any:
    """The checked parameters of law ``name`` at controller period
    ``period_s`` with ``settings`` (``NAME: value``) applied to ``base`` (the
    law's defaults if None); a UserError names an unknown setting or a bad
    value."""
    if name not in _FACTORIES:
        raise UserError(f"unknown controller {name!r}; known: {', '.join(law_names())}")
    settings = dict(settings or {})
    builder = _PARAMETERS.get(name)
    if builder is None:
        if settings:
            raise UserError(f"controller {name!r} takes no parameters (got "
                            f"{', '.join(sorted(settings))})")
        return base
    return builder(float(period_s), settings, base)


def check_law(config) -> None:
    """A run configuration's law (``controller``) and its ``controller_params``
    are known and valid: checked before any process starts (a UserError naming
    the bad one)."""
    law_parameters(config.controller, config.controller_period_ms / 1000.0,
                   config.controller_params)


def law_devices(law) -> tuple[str, ...]:
    """The CPU_0 devices a law reads (its ``devices``; none by default)."""
    return tuple(getattr(law, "devices", ()) or ())


_PI_SETTINGS = ("K_P", "K_I", "limit")


def _pi_parameters(period_s: float, settings: dict, base=None):
    unknown = [n for n in settings if n not in _PI_SETTINGS]
    if unknown:
        raise UserError(f"unknown PI parameter {unknown[0]!r}; known: {', '.join(_PI_SETTINGS)}")
    g = base if base is not None else PiGains()
    for name, value in settings.items():
        if isinstance(value, bool) or isinstance(value, str):
            raise UserError(f"PI {name} = {value!r}: expected a number"
                            + (" or 3 numbers" if name != "limit" else ""))
        g = replace(g, **{name: value})
    return replace(g, period=period_s).validated()


def _impedance_parameters(period_s: float, settings: dict, base=None):
    # deferred: start-up cost (the impedance model imports scipy.linalg: 0.2 s; a run of the PI
    # law never checks impedance parameters; docs/runtime.md, Start-up)
    from controller.impedance.parameters import ImpedanceParameters, parameters_with

    p = base if base is not None else ImpedanceParameters()
    return parameters_with(replace(p, period=period_s), settings)


def _pi_factory(robot, parameters=None) -> ControllerLaw:
    return PiLaw.for_robot(robot, parameters)


def _impedance_factory(robot, parameters=None) -> ControllerLaw:
    # deferred: start-up cost (the impedance law's pinocchio model and scipy.linalg: 0.3 s; built
    # only when a run starts with it or switches to it; real time builds it before the start:
    # controller/processes/cpu2.py, _warm_up; docs/runtime.md, Start-up)
    from controller.impedance.law import ImpedanceLaw

    return ImpedanceLaw(robot, parameters)


register_law("pi", _pi_factory, _pi_parameters)
register_law("impedance", _impedance_factory, _impedance_parameters)
