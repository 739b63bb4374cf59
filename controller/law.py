"""The controller law interface of CPU_2: what the control cycle runs every
period, and what the planner's closed-loop energy model calls directly.

A law turns (setpoint, measured joint angles) into servo driver counts, one
integer per joint driver, already clipped. It holds its own state (integrals,
filters, an impedance model) and nothing else: it never touches registers,
never waits, and takes any further sensor data (a wrench) from collaborators
handed to it at construction.

Laws are made by name through a small registry, so the switch controller task
and the operator interface can select them; a later law registers itself with
:func:`register_law`.

>>> law = make_law("pi", "v15")
>>> law.reset(HoldState(q=[0.0, 0.0, 0.0], servo_counts=[0, 0, 0]))
>>> law.update([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]).tolist()
[0, 0, 0]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol, Sequence, runtime_checkable

import numpy as np

from v15hil.errors import UserError

__all__ = ["ControllerLaw", "HoldState", "law_names", "make_law", "register_law"]


@dataclass(frozen=True)
class HoldState:
    """Where a law starts from: the joint angles being held (rad) and the servo
    counts being output now (None: nothing was output, e.g. after power-on)."""

    q: Sequence[float]
    servo_counts: Sequence[int] | None = None


@runtime_checkable
class ControllerLaw(Protocol):
    """One controller of CPU_2 (PI joint position, impedance, ...)."""

    name: str

    @property
    def period(self) -> float:
        """Controller period (s) the law's parameters are meant for."""

    @property
    def parameters(self) -> Any:
        """The law's current parameters (gains, period, ...)."""

    def validate(self, parameters: Any) -> Any:
        """Check parameters without applying them; raise UserError naming the fault."""

    def set_parameters(self, parameters: Any) -> None:
        """Apply validated parameters; they take effect at the next update."""

    def reset(self, state: HoldState | None = None) -> None:
        """Clear the law's state; with a HoldState, start bumpless from it."""

    def update(self, setpoint: Sequence[float], measured: Sequence[float]) -> np.ndarray:
        """One cycle: int64 servo driver counts per joint, clipped."""


_FACTORIES: dict[str, Callable[..., ControllerLaw]] = {}


def register_law(name: str, factory: Callable[..., ControllerLaw]) -> None:
    """Make ``factory(robot, parameters=None)`` selectable as ``name``."""
    _FACTORIES[name] = factory


def law_names() -> list[str]:
    return sorted(_FACTORIES)


def make_law(name: str, robot="v15", parameters: Any = None) -> ControllerLaw:
    """A new law instance by name for a robot (name of robots.toml or Robot)."""
    if name not in _FACTORIES:
        raise UserError(f"unknown controller {name!r}; known: {', '.join(law_names())}")
    return _FACTORIES[name](robot, parameters)


def _pi_factory(robot, parameters=None) -> ControllerLaw:
    from controller.pi_law import PiLaw

    return PiLaw.for_robot(robot, parameters)


def _impedance_factory(robot, parameters=None) -> ControllerLaw:
    from controller.impedance.law import ImpedanceLaw

    return ImpedanceLaw(robot, parameters)


register_law("pi", _pi_factory)
register_law("impedance", _impedance_factory)
