"""Barrier and penalty terms of planner.md, added to the objective.

- E1, limit barrier: 1 / (C1 (limit - peak)), C1 = 1e6, with peak the largest
  magnitude of the limited quantity (motor torque, or armature current for
  the V15) on the trajectory;
- E2, positive-time barrier (free-time problems): 1 / (C2 omega), C2 = 1e10;
- E3, late-arrival penalty: 0 if t_f <= t_p, else K3 (t_f - t_p).

A trajectory outside a barrier (peak at or over the limit, omega <= 0) or
otherwise inadmissible gets the finite cost ``inadmissible_cost * (1 +
excess)``, growing with the relative excess (of the peak over its limit, of a
negative time, and the model's own: how far outside its band a move that
did not end stands, in tolerances), so that a line search is led back
rather than stopped by an infinity.

>>> p = Penalties(late_arrival=True, t_p=10.0, K3=5.0)
>>> round(p.terms(peak=4.0, limit=5.0, omega=12.0, free_time=True)["E3"], 6)
10.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Penalties"]


@dataclass(frozen=True)
class Penalties:
    """Which terms are on and their constants."""

    barrier: bool = True          # E1
    C1: float = 1.0e6
    positive_time: bool = True    # E2 (free-time problems only)
    C2: float = 1.0e10
    late_arrival: bool = False    # E3
    t_p: float | None = None      # s
    K3: float = 0.0               # cost units per second late
    inadmissible_cost: float = 1.0e9

    def terms(self, peak: float, limit: float, omega: float, free_time: bool) -> dict:
        """The active terms, each a float (inf outside a barrier)."""
        out = {}
        if self.barrier:
            margin = limit - peak
            out["E1"] = 1.0 / (self.C1 * margin) if margin > 0 else float("inf")
        if free_time and self.positive_time:
            out["E2"] = 1.0 / (self.C2 * omega) if omega > 0 else float("inf")
        if self.late_arrival and self.t_p is not None:
            out["E3"] = self.K3 * max(0.0, omega - self.t_p)
        return out

    def cost(self, objective: float | None, peak: float, limit: float, omega: float,
             free_time: bool, admissible: bool = True,
             excess: float = 0.0) -> tuple[float, dict]:
        """(objective + terms, terms); the inadmissible cost where a barrier
        is crossed, the model found the trajectory inadmissible, or the
        objective is missing; ``excess``: the model's measure of how far the
        trajectory is from admissible (0 if it has none)."""
        terms = self.terms(peak, limit, omega, free_time)
        finite = all(v != float("inf") for v in terms.values())
        if admissible and finite and objective is not None and objective == objective:
            return float(objective) + sum(terms.values()), terms
        excess = float(excess)
        excess = max(0.0, excess) if math.isfinite(excess) else 1.0e6
        excess += max(0.0, (peak - limit) / limit) if limit > 0 else 0.0
        excess += max(0.0, -omega)
        return self.inadmissible_cost * (1.0 + excess), terms
