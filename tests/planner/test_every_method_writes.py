"""Every method on every built-in problem returns an optimum that can be
written and executed (docs/planner.md, "Constraints"): ``v15 plan --out``
writes it (the writer checks the step rule line by line), the file read
back holds the problem's constraints, and its energy in the problem's model
(``v15 evaluate --setpoints``) is the plan's own within 1 %.

The budgets are small (a few tens of evaluations; the closed-loop
collocation on one mesh), so the optima are early ones: what is under test
is that whatever a method returns is executable, not how good it is."""

from __future__ import annotations

import json

import pytest

from planner.methods import METHOD_NAMES
from planner.problem import builtin_problems, load_problem
from v15hil.cli import main

CLOSED_LOOP = ("v15-pick-place", "v15-pick-place-improved-friction")


def _plan(problem, method, out, capsys):
    budget = "12" if problem in CLOSED_LOOP else "40"
    rc = main(["plan", problem, "--method", method, "--max-evaluations", budget,
               "--executor", "serial", "--quiet", "--json", "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    return json.loads(captured.out)


def _small(method, problem):
    """The method on a small budget where the command's options cannot make
    one (collocation: on the closed loop one coarse mesh and a short polish,
    elsewhere two meshes; the full DP: one velocity point per joint, not
    (3 x 3)^J grid points per stage); None: the command's own."""
    if method == "collocation":
        from planner.collocation import Collocation

        if problem in CLOSED_LOOP:
            return Collocation(mesh=16, max_mesh=16, polish=20, polish_warp=10)
        # two meshes, not four (the README's tour runs the three-link's default, tests/test_readme.py)
        return Collocation(mesh=8, max_mesh=16)
    if method == "dp":
        from planner.baselines import FullDp

        return FullDp(stages=3, points=3, velocity_points=1, max_evaluations=250)
    return None


def _plan_with(optimizer, problem, method, out):
    """``v15 plan``'s path through the API: the method, then the command's writer."""
    from planner.setpoint_output import write_planned

    p = load_problem(problem)
    try:
        r = optimizer.run(p)
        write_planned(out, p, r.trajectory, r.best, method, r.representation,
                      r.evaluations, "test")
        return r.summary()
    finally:
        p.close()


@pytest.mark.parametrize("problem", builtin_problems())
@pytest.mark.parametrize("method", METHOD_NAMES)
def test_the_optimum_is_written_and_holds_the_constraints(problem, method, tmp_path, capsys):
    out = tmp_path / "plan.sp"
    optimizer = _small(method, problem)
    if optimizer is not None:
        plan = _plan_with(optimizer, problem, method, out)
    else:
        plan = _plan(problem, method, out, capsys)
    assert plan["admissible"], plan.get("reason")
    assert out.exists()
    rc = main(["evaluate", problem, "--setpoints", str(out), "--json"])
    again = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert again["admissible"], again.get("reason")
    if plan["energy_J"] is None:          # minimum time: the file ends on the next line
        period = load_problem(problem).energy.period
        assert plan["duration_s"] <= again["duration_s"] < plan["duration_s"] + period + 1e-9
    else:
        assert again["energy_J"] == pytest.approx(plan["energy_J"], rel=0.01, abs=1e-3)
