"""Problem files: the built-in problems carry planner.md's inputs; bad files
are refused with a message naming the field."""

import numpy as np
import pytest

from planner.problem import ProblemError, builtin_problems, load_problem, parse_problem
from v15base.errors import UserError

GOOD = """
[problem]
name = "t"
robot = "three-link"

[start]
q = [0.0, 0.0, 0.0]

[end]
q = [0.8, 0.8, -0.8]

[time]
mode = "free"
initial = 10.0

[energy]
model = "inverse"

[time_domain]
knots = [0.0, 1.0]
values = [[0.0, 0.0, 0.0], [0.8, 0.8, -0.8]]
"""


def test_builtin_problems():
    assert builtin_problems() == ["single-link-min-energy", "single-link-min-time",
                                  "three-link", "three-link-same-sense", "v15-pick-place",
                                  "v15-pick-place-improved-friction"]
    for name in builtin_problems():
        load_problem(name)


def test_v15_pick_place_inputs():
    p = load_problem("v15-pick-place")
    assert p.robot_name == "v15" and p.time_mode == "fixed" and p.time_initial == 20.0
    assert p.energy.model == "closed-loop" and p.quantity == "current" and p.limit == 18.2
    np.testing.assert_array_equal(p.q_start, [0.7853, -0.7853, -0.524])
    np.testing.assert_array_equal(p.q_end, [-2.356, -0.7853, -0.524])
    np.testing.assert_array_equal(p.knots, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(p.knot_values[1], [-0.7853, -0.7853, -0.524])
    assert p.representation == "c2"
    assert [v.shape[0] for v in p.phase_vertices] == [5, 9, 5]


def test_three_link_and_single_link_inputs():
    p = load_problem("three-link")
    assert p.free_time and p.time_initial == 10.0 and p.limit == 5.0
    assert p.penalties.late_arrival and p.penalties.t_p == 10.0
    assert p.tolerances.epsilon == 0.01 and p.tolerances.delta == 0.01
    slmt = load_problem("single-link-min-time")
    assert slmt.objective == "time" and slmt.energy.actuator == "A1" and slmt.limit == 30.0
    assert slmt.penalties.barrier and slmt.penalties.positive_time
    slme = load_problem("single-link-min-energy")
    assert slme.energy.actuator == "B2" and slme.penalties.late_arrival
    np.testing.assert_array_equal(slme.q_end, [1.57])


def test_all_representations_start_from_the_same_curve():
    p = load_problem("v15-pick-place")
    t = np.linspace(0, 20, 101)
    ref = p.initial_time_domain("c2").sample(t).q
    for kind in ("c1", "quartic"):
        np.testing.assert_allclose(p.initial_time_domain(kind).sample(t).q, ref, atol=1e-12)


def test_load_by_path(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(GOOD)
    assert load_problem(f).name == "t"
    assert load_problem(str(f)).initial_time_domain().duration == 10.0


def edit(old, new):
    assert old in GOOD
    return GOOD.replace(old, new)


@pytest.mark.parametrize("text,field", [
    (GOOD.replace('mode = "free"\n', ""), "[time].mode: missing"),
    (edit('mode = "free"', 'mode = "sometimes"'), "[time].mode: 'sometimes' is not one of"),
    (edit("initial = 10.0", "initial = -1.0"), "[time].initial: must be positive"),
    (edit("q = [0.0, 0.0, 0.0]", "q = [0.0, 0.0]"), "[start].q: expected shape [3]"),
    (edit('robot = "three-link"', 'robot = "puma"'), "[problem].robot: 'puma' is not one of"),
    (edit('model = "inverse"', 'model = "closed-loop"'), "[energy].model: robot 'three-link' has no servo"),
    (edit('model = "inverse"', 'model = "inverse"\nsampels = 10'), "[energy].sampels: unknown field"),
    (edit("knots = [0.0, 1.0]", "knots = [0.1, 1.0]"), "[time_domain].knots: scaled times"),
    (edit("[0.8, 0.8, -0.8]]", "[0.8, 0.7, -0.8]]"), "[time_domain].values: last row"),
    (GOOD + "\n[penalties]\nE3 = true\n", "[penalties].t_p: missing"),
    (GOOD + "\n[[phase.joint]]\nvertices = [[0.1, 0.0], [0.8, 0.0]]\n", "[phase].joint: expected 3"),
    (GOOD.replace("[problem]", "[problem\n"), "not valid TOML"),
    (GOOD.replace("[energy]\nmodel", "[energy]\nmeasure = 'heat'\nmodel"), "[energy].measure"),
])
def test_bad_problem_files_are_refused_naming_the_field(text, field):
    with pytest.raises(ProblemError) as exc:
        parse_problem(text, "bad.toml")
    assert str(exc.value).startswith("bad.toml: ")
    assert field in str(exc.value)
    assert isinstance(exc.value, UserError)


def test_bad_phase_vertices_are_refused():
    joint = "[[phase.joint]]\nvertices = {}\n"
    ok = [[0.0, 0.0], [0.4, 0.3], [0.8, 0.0]]
    bad_start = [[0.1, 0.0], [0.4, 0.3], [0.8, 0.0]]
    text = GOOD + joint.format(bad_start) + joint.format(ok) + joint.format(
        [[0.0, 0.0], [-0.4, -0.3], [-0.8, 0.0]])
    with pytest.raises(ProblemError, match=r"\[phase.joint\[1\]\].vertices: first vertex"):
        parse_problem(text, "bad.toml")
    backwards = [[0.0, 0.0], [0.4, -0.3], [0.8, 0.0]]    # moves right with thetadot < 0
    text = GOOD + joint.format(backwards) + joint.format(ok) + joint.format(
        [[0.0, 0.0], [-0.4, -0.3], [-0.8, 0.0]])
    with pytest.raises(ProblemError, match="not a valid motion"):
        parse_problem(text, "bad.toml")


def test_unknown_problem_name():
    with pytest.raises(ProblemError, match="built-in problems are"):
        load_problem("no-such-problem")


def test_leaving_the_joint_range_is_inadmissible():
    p = load_problem("v15-pick-place")
    from planner.splines import c2_cubic
    from planner.trajectory import TimeDomainTrajectory

    values = p.knot_values.copy()
    values[1, 1] = -2.6                       # joint 2 below its -2.30 rad limit
    ev = p.evaluate(TimeDomainTrajectory(c2_cubic(p.knots, values), 20.0))
    assert not ev.admissible and "joint 2 leaves its range" in ev.reason
    assert ev.cost >= p.penalties.inadmissible_cost


def test_a_trajectory_the_loop_cannot_follow_is_inadmissible():
    """The planner holds every trajectory to the step rule it will be written
    and executed under (controller.follow_limits): an optimum is always
    writable. The pick and place in 1.5 s needs 2.1 rad/s on joint 1, more
    than the loop's 1.84 rad/s."""
    from controller.follow_limits import follow_limits
    from planner.trajectory import TimeDomainTrajectory

    p = load_problem("v15-pick-place")
    slow = p.initial_time_domain()
    assert p.evaluate(slow).admissible
    fast = TimeDomainTrajectory(slow.spline, 1.5)
    speed = np.abs(np.diff(fast.setpoints(0.01).q, axis=0)).max(axis=0) / 0.01
    assert speed[0] > follow_limits("v15").speed[0]
    ev = p.evaluate(fast)
    assert not ev.admissible and "break the step rule" in ev.reason
    assert "joint 1 steps" in ev.reason


def test_the_step_rule_is_the_controllers_whatever_robot_the_model_is_built_on():
    """A problem planned on another robot's model (an identified robot file,
    a truth) is still written for and executed by the V15's controller: its
    constraints hold the V15's step rule, the one the writer and CPU_2 check,
    not a rule derived from the model's masses."""
    from controller.follow_limits import follow_limits

    p = load_problem("v15-pick-place").with_robot("v15-mismatch")
    rule = p.constraints.rule
    assert rule.robot == "v15"
    np.testing.assert_array_equal(rule.acceleration, follow_limits("v15").acceleration)
    assert follow_limits(p.robot).acceleration[1] != rule.acceleration[1]
