"""The end of a move, one rule for the planner's model and the measurement:
a trajectory whose setpoints arrive but whose arm does not is inadmissible
in the evaluator and in ``v15 validate``, with the joint, how far and how
fast; the two verdicts agree; and every planning method's result on the
pick and place ends at its goal when it is executed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner.methods import METHOD_NAMES, make_method
from planner.move_end import judge
from planner.problem import load_problem, parse_problem
from planner.setpoint_output import write_planned
from planner.splines import c2_cubic
from planner.trajectory import TimeDomainTrajectory
from planner.validation.validate import validate
from robot_model.parameters import MoveEndRule
from v15hil.cli import main as v15

from .conftest import PERIOD, Q_START, ROBOT

RULE = ROBOT.move_end


def short_move_problem(settle_s: float, seconds: float = 1.0) -> str:
    goal = Q_START + np.array([0.3, 0.0, 0.0])
    return f"""
[problem]
name = "short-move"
robot = "v15"
[start]
q = {Q_START.tolist()}
[end]
q = {goal.tolist()}
[time]
mode = "fixed"
initial = {seconds}
[energy]
model = "closed-loop"
settle_s = {settle_s}
[limits]
quantity = "current"
[time_domain]
representation = "c2"
knots = [0.0, 1.0]
values = [{Q_START.tolist()}, {goal.tolist()}]
"""


def move(seconds: float = 1.0) -> TimeDomainTrajectory:
    """Joint 1 by 0.3 rad, rest to rest: the setpoints arrive at ``seconds``,
    the arm lags them by about 30 mrad and needs about 1.3 s more."""
    return TimeDomainTrajectory(c2_cubic([0.0, 1.0], [Q_START, Q_START + [0.3, 0.0, 0.0]]),
                                seconds)


def test_the_rule_on_known_signals():
    rule = MoveEndRule(1e-3, 5e-3, 0.03, 0.1)
    goal = [0.0, 0.0]
    settled = np.zeros((10, 2))
    settled[:5, 0] = [5e-3, 4e-3, 3e-3, 2e-3, 1e-3]          # joint 1 creeps in, 0.1 rad/s
    end = judge(rule, settled, goal, 0.01)
    # (the step from 1 mrad to the goal is the last one at 0.1 rad/s)
    assert end.ended and end.settling_time_s == pytest.approx(0.06)
    # still creeping at the end: not ended, and the reason names joint, distance and speed
    creeping = settled.copy()
    creeping[:, 1] = np.linspace(0.0, 0.9e-3, 10)             # 0.01 rad/s, inside 1 mrad
    end = judge(rule, creeping, goal, 0.01)
    assert not end.ended and "joint 2" in end.reason and "0.01 rad/s" in end.reason
    # in the band for less than the dwell
    late = np.zeros((10, 2))
    late[:8, 0] = 0.01
    end = judge(rule, late, goal, 0.01)
    assert not end.ended and "dwell" in end.reason
    # symmetric: the rule does not care about the side of the goal
    assert judge(rule, -settled, goal, 0.01).settling_time_s == end_time(settled, rule)


def end_time(q, rule):
    return judge(rule, q, [0.0, 0.0], 0.01).settling_time_s


def test_setpoints_that_arrive_with_an_arm_that_does_not(tmp_path, capsys):
    """The same move with a 0.3 s allowance: the setpoints are at the goal,
    the arm is not; with the robot's 1.5 s it has ended. Evaluator and
    validate say the same, with the same final error."""
    verdicts = {}
    for settle in (0.3, 1.5):
        problem = parse_problem(short_move_problem(settle))
        try:
            ev = problem.evaluate(move())
        finally:
            problem.close()
        end = ev.result.figures["move_end"]
        path = tmp_path / f"settle-{settle}.sp"
        write_planned(path, problem, move(), ev, "evaluate", "c2", 1, "test")
        for engine in ("inprocess", "processes"):
            record = tmp_path / f"settle-{settle}-{engine}.mcap"
            rc = v15(["validate", str(path), "--engine", engine, "--json", "--record", str(record)])
            d = json.loads(capsys.readouterr().out)
            verdicts[settle, engine] = (rc, d)
            assert d["admissible"] == ev.admissible == end["ended"]
            assert rc == (0 if end["ended"] else 3)
            assert d["settle_s"] == settle and d["settle_from"] == "header"
            # one rule on the same signals: the same end to the encoder count
            assert d["final_error_rad"] == pytest.approx(end["final_error_rad"], abs=2e-5)
        if settle == 0.3:
            assert not ev.admissible and "did not end" in ev.reason and "joint 1" in ev.reason
            assert "mrad from its goal" in ev.reason
            # the cost leads a line search back: worse the further out
            assert ev.cost > problem.penalties.inadmissible_cost
        else:
            assert ev.admissible and end["settling_time_s"] > 1.0
    rc, d = verdicts[0.3, "processes"]
    assert "did not end" in d["reason"] and "joint 1" in d["reason"]
    assert abs(d["final_error_rad"][0]) > RULE.position_tol_rad


def test_the_engines_measure_the_same_file_within_the_bound(tmp_path):
    problem = parse_problem(short_move_problem(1.5, seconds=3.0))
    try:
        traj = move(3.0)
        ev = problem.evaluate(traj)
    finally:
        problem.close()
    path = tmp_path / "m.sp"
    write_planned(path, problem, traj, ev, "evaluate", "c2", 1, "test")
    a = validate(path, engine="inprocess", record=tmp_path / "a.mcap")
    b = validate(path, engine="processes", record=tmp_path / "b.mcap")
    bound = max(a.measurement.quantisation_bound_J, b.measurement.quantisation_bound_J)
    assert abs(a.measured_energy_J - b.measured_energy_J) <= bound
    # the same start, the same sample instants: the same codes, the same energy
    assert a.measured_energy_J == pytest.approx(b.measured_energy_J, abs=1e-9)
    assert a.move_end.final_error_rad == b.move_end.final_error_rad
    for r in (a, b):
        assert abs(r.energy_parts["quantisation_J"]) <= r.measurement.quantisation_bound_J
        assert r.model_energy_J == pytest.approx(ev.result.energy_J)
    # in one process the model is the plant, to the last bit
    assert a.energy_parts["model_error_J"] == pytest.approx(0.0, abs=1e-6)


CLOSED_LOOP = {"v15-pick-place": "nominal", "v15-pick-place-improved-friction":
               "v15-improved-friction"}      # built-in closed-loop problems, their plants


@pytest.mark.parametrize("name", sorted(CLOSED_LOOP))
@pytest.mark.parametrize("method", METHOD_NAMES)
def test_every_method_ends_at_its_goal_in_execution(method, name, tmp_path):
    """Each method's result on each closed-loop problem (40 closed-loop runs),
    written and executed on the plant it was planned for: admissible, ended
    within the window, as its model said, and no worse than where it started."""
    problem = load_problem(name)
    try:
        # dp: its smallest grid (one angle, three velocities per joint: 27 points)
        options = {"points": 1} if method == "dp" else {}
        opt = make_method(method, max_evaluations=40, seed=1, **options)
        result = opt.run(problem)
        best = result.best
        path = tmp_path / f"{method}.sp"
        write_planned(path, problem, result.trajectory, best, method, result.representation,
                      result.evaluations, "test")
    finally:
        problem.close()
    assert best.admissible, best.reason
    assert best.cost <= result.initial.cost
    d = validate(path, CLOSED_LOOP[name], engine="inprocess",
                 record=tmp_path / f"{method}.mcap").as_dict()
    assert d["admissible"], d["reason"]
    assert d["model_energy_J"] == pytest.approx(d["plant_energy_J"], rel=1e-9)   # its own plant
    assert np.abs(d["final_error_rad"]).max() <= RULE.position_tol_rad
    assert np.abs(d["move_end"]["final_speed_rad_s"]).max() <= RULE.speed_tol_rad_s
    assert d["settling_time_s"] == pytest.approx(best.result.figures["move_end"]["settling_time_s"])


@pytest.mark.parametrize("value, message", [
    (-1.0, "expected seconds in 0..60"), (600.0, "expected seconds in 0..60"),
    ('"long"', "expected seconds in 0..60"), (0.005, "not a whole number of controller periods"),
])
def test_a_bad_settling_allowance_is_refused_naming_the_file(tmp_path, capsys, value, message):
    from controller.setpoint_file import write_setpoints

    t = np.arange(11) * PERIOD
    q = np.tile(Q_START, (11, 1))
    path = tmp_path / "bad.sp"
    write_setpoints(path, t, q, header={"robot": "v15", "period_s": PERIOD})
    text = path.read_text().replace("# period_s = 0.01\n", f"# period_s = 0.01\n# settle_s = {value}\n")
    path.write_text(text)
    record = tmp_path / "bad.mcap"
    assert v15(["validate", str(path), "--engine", "inprocess", "--record", str(record)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "settle_s" in err and message in err
    assert not record.exists()                      # refused before anything ran


def test_a_problem_allowance_must_be_whole_periods():
    with pytest.raises(Exception, match=r"settle_s = 0.005 s: not a whole number"):
        problem = parse_problem(short_move_problem(0.005))
        try:
            problem.evaluate(move())
        finally:
            problem.close()
    with pytest.raises(Exception, match=r"settle_s: must be at most 60"):
        parse_problem(short_move_problem(100.0))
