"""The report's profiles: how each row of the V15 pick-and-place table is
planned (a method, its options and budget, the row it starts from), per
profile. Plain data, importing nothing heavy: ``v15 report --help`` offers
the profiles by name (docs/runtime.md, Start-up); :mod:`planner.validation.plan_rows`
plans by them (its docstring says what each profile is for).

>>> sorted(PROFILES)
['quick', 'reference', 'smoke']
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["PROFILES", "RowPlan"]


@dataclass(frozen=True)
class RowPlan:
    """How one row is planned: a method (``evaluate`` for the initial
    trajectory), its options, and the row whose result it starts from."""

    method: str
    options: dict = field(default_factory=dict)
    start: str | None = None


PROFILES: dict[str, dict[str, RowPlan]] = {
    "reference": {
        "initial": RowPlan("evaluate"),
        "time3": RowPlan("mdp-time", {"stages": 3, "points": 5, "spacing": 0.2}, "initial"),
        "time5": RowPlan("mdp-time", {"stages": 5, "points": 3, "spacing": 0.2}, "time3"),
        "phase": RowPlan("mdp-phase", {"points": 3, "spacing": 0.1}, "time3"),
    },
    "quick": {
        "initial": RowPlan("evaluate"),
        "time3": RowPlan("mdp-time", {"stages": 3, "points": 5, "spacing": 0.2,
                                      "max_passes": 3, "max_evaluations": 600}, "initial"),
        "time5": RowPlan("powell", {"stages": 5, "max_evaluations": 120}, "time3"),
        "phase": RowPlan("mdp-phase", {"points": 3, "spacing": 0.1, "max_evaluations": 600},
                         "time3"),
    },
    # the pipeline end to end in seconds (tests): each method stops at its budget
    "smoke": {
        "initial": RowPlan("evaluate"),
        "time3": RowPlan("mdp-time", {"stages": 3, "points": 5, "spacing": 0.2,
                                      "max_evaluations": 2}, "initial"),
        "time5": RowPlan("powell", {"stages": 5, "max_evaluations": 2}, "time3"),
        "phase": RowPlan("mdp-phase", {"points": 3, "spacing": 0.1, "max_evaluations": 2},
                         "time3"),
    },
}
