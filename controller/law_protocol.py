"""What every controller law of CPU_2 is: the :class:`ControllerLaw`
protocol the control cycle runs every period (and the planner's closed-loop
energy model calls directly), and the :class:`HoldState` a law starts from.
The laws by name are in :mod:`controller.law`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np

__all__ = ["ControllerLaw", "HoldState"]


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
