"""The names the planner's command line offers, in a module that imports
nothing heavy (``v15 --help`` builds every parser; docs/runtime.md,
Start-up): the methods, the spline kinds, the executors, the built-in
problems. The modules that implement them take these names from here.

>>> METHOD_NAMES[0], KINDS, EXECUTORS[-1]
('powell', ('c1', 'c2', 'quartic'), 'serial')
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["BUILTIN_DIR", "EXECUTORS", "KINDS", "METHOD_NAMES", "PARALLEL_METHODS",
           "builtin_problems", "wants_pool"]

# planner.methods.make_method builds each
METHOD_NAMES = ("powell", "mdp-time", "mdp-phase", "mdp-time+phase", "mdp+powell", "dp",
                "annealing", "genetic", "dual-annealing", "collocation")
# methods whose evaluations come in independent batches (worth a process pool); collocation's
# come in batches in its closed-loop polish only (wants_pool)
PARALLEL_METHODS = ("mdp-time", "mdp-phase", "mdp-time+phase", "mdp+powell", "dp", "genetic",
                    "collocation")
# the time-domain splines of planner.splines
KINDS = ("c1", "c2", "quartic")
# where planner.parallel runs independent evaluations
EXECUTORS = ("local", "dask", "serial")
# the built-in problem files (planner.problem.load_problem reads them by name)
BUILTIN_DIR = Path(__file__).with_name("problems")


def wants_pool(method: str, problem) -> bool:
    """Whether ``method`` on ``problem`` evaluates in batches worth a
    process pool (collocation only on closed-loop problems: its polish)."""
    if method == "collocation":
        return problem.energy.model == "closed-loop"
    return method in PARALLEL_METHODS


def builtin_problems() -> list[str]:
    """The names of the built-in problems, sorted."""
    return sorted(f.stem for f in BUILTIN_DIR.glob("*.toml"))
