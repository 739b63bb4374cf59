"""What every energy model returns, and the models by name.

A model has ``evaluate(trajectory) -> EnergyResult``. The result carries the
energy, whether the trajectory is admissible and the figure that decides it
(the peak of the limited quantity: motor torque or armature current), plus
named secondary figures.

>>> r = EnergyResult(12.5, True, 10.0, "torque", 3.5, 5.0)
>>> r.peak_key, r.margin
('peak_torque_Nm', 1.5)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

__all__ = ["EnergyModel", "EnergyResult", "LIMITED_QUANTITIES", "PEAK_KEYS"]

LIMITED_QUANTITIES = ("torque", "current")
PEAK_KEYS = {"torque": "peak_torque_Nm", "current": "peak_current_A"}


@dataclass(frozen=True)
class EnergyResult:
    """:ivar energy_J: energy consumed (None where the model has no energy,
        the A1 actuator whose cost is time).
    :ivar admissible: no limit reached.
    :ivar duration_s: motion time.
    :ivar quantity: "torque" (motor torque, N m) or "current" (armature, A).
    :ivar peak: largest magnitude of that quantity met.
    :ivar limit: its limit.
    :ivar figures: further named results (other energy measures, tracking
        error, ...).
    :ivar reason: why the trajectory is inadmissible (None if admissible).
    """

    energy_J: float | None
    admissible: bool
    duration_s: float
    quantity: str
    peak: float
    limit: float
    figures: dict = field(default_factory=dict)
    reason: str | None = None

    @property
    def peak_key(self) -> str:
        return PEAK_KEYS[self.quantity]

    @property
    def margin(self) -> float:
        return self.limit - self.peak


class EnergyModel(Protocol):
    name: str
    quantity: str

    def evaluate(self, trajectory) -> EnergyResult: ...
