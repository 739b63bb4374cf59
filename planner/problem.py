"""Planning problems: TOML files (docs/problem_files.md), validated field by
field, and the built-in problems of planner.md in planner/problems/.

A :class:`Problem` knows its robot, end states, motion time, energy model,
limits, penalties, tolerances and initial trajectories (time-domain knots
and phase-space control vertices), and turns a trajectory into a cost
(:meth:`Problem.evaluate`).

>>> p = load_problem("three-link")
>>> p.robot.name, p.free_time, p.initial_time_domain().duration
('three-link', True, 10.0)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from controller.pi_law import PiGains
from planner.move_end import MAX_SETTLE_S
from planner.bspline import PhaseCurve, PhaseTrajectory
from planner.constraints import Constraints, constraints_of
from planner.drive_model import MEASURES
from planner.energy import LIMITED_QUANTITIES, EnergyResult
from planner.energy_closed_loop import ClosedLoopModel
from planner.energy_inverse import InverseDynamicsModel, default_quantity
from planner.names import BUILTIN_DIR, builtin_problems
from planner.penalties import Penalties
from planner.robot_choice import controller_robot, resolve_robot
from planner.single_link import ACTUATORS, SingleLinkModel
from planner.splines import KINDS, build_spline, c2_slopes
from planner.trajectory import TimeDomainTrajectory
from robot_model.parameters import ParameterError, SingleLinkArm, load_robot, robot_names
from v15base.errors import UserError
from v15base.text_file import parse_toml, read_text_file
from v15base.toml_fields import Fields

__all__ = [
    "BUILTIN_DIR",
    "Evaluation",
    "Problem",
    "ProblemError",
    "builtin_problems",
    "load_problem",
    "parse_problem",
]

OBJECTIVES = ("energy", "time")
ENERGY_MODELS = ("inverse", "closed-loop", "single-link")
TIME_MODES = ("fixed", "free")


class ProblemError(UserError, ValueError):
    """A problem file is malformed; the message names the file and the field."""


# ---------------------------------------------------------------- validation


MAX_TEXT = 1024 * 1024          # characters of a problem file
# the bound of every number of a problem file (docs/problem_files.md, "bounds")
BOUNDS = {
    "time": (1.0e-3, 1.0e4),     # s: [time].initial, [penalties].t_p
    "samples": 100_000,          # [energy].samples, [phase].points_per_segment
    "limit": 1.0e6,              # [limits].value (N m or A)
    "weight": 1.0e15,            # penalty weights, costs and tolerances
    "evaluations": 10_000_000,   # [tolerances].max_evaluations
    "angle": 100.0,              # rad: |[start].q|, |[end].q| (and the joint range if known)
    "speed": 1000.0,             # rad/s: |[start].qd|, |[end].qd|
}


class _Fields(Fields):
    """One table of a problem file, errors naming ``source: [table].key``."""

    def __init__(self, source: str, table: dict, where: str) -> None:
        super().__init__(source, table, where, ProblemError)

    def name(self, key) -> str:
        if not self.where:
            return f"[{key}]"
        return f"[{self.where}].{key}" if key else f"[{self.where}]"

    def child(self, table: dict, key: str) -> "_Fields":
        return _Fields(self.source, table, f"{self.where}.{key}" if self.where else key)


# ---------------------------------------------------------------- the problem


@dataclass(frozen=True)
class EnergySpec:
    model: str
    samples: int = 401
    measure: str = "supply"
    include_quiescent: bool = False
    actuator: str = "B2"
    period: float = 0.01
    settle_s: float | None = None     # closed loop: None = the robot's move_end.settle_s
    plant_step: float | None = None


@dataclass(frozen=True)
class Tolerances:
    epsilon: float = 0.01
    delta: float = 0.01
    xtol: float = 1.0e-4
    max_interior: int = 7
    max_evaluations: int = 20000


@dataclass(frozen=True)
class Evaluation:
    """The cost of one trajectory and what it is made of."""

    cost: float
    objective: float | None
    result: EnergyResult
    terms: dict
    admissible: bool
    reason: str | None = None

    def summary(self) -> dict:
        r = self.result
        return {"energy_J": r.energy_J, "cost": self.cost, "admissible": self.admissible,
                "duration_s": r.duration_s, r.peak_key: r.peak}


@dataclass(frozen=True)
class Problem:
    name: str
    description: str
    source: str
    text: str
    robot_name: str
    objective: str
    q_start: np.ndarray
    qd_start: np.ndarray
    q_end: np.ndarray
    qd_end: np.ndarray
    time_mode: str
    time_initial: float
    energy: EnergySpec
    quantity: str
    limit: float
    penalties: Penalties
    tolerances: Tolerances
    representation: str
    knots: np.ndarray
    knot_values: np.ndarray
    knot_slopes: np.ndarray | None
    phase_vertices: tuple[np.ndarray, ...] | None
    axis_fraction: float = 0.5
    points_per_segment: int = 64
    joint_range: tuple[np.ndarray, np.ndarray] | None = None
    joint_speed: np.ndarray | None = None
    _models: dict = field(default_factory=dict, compare=False, repr=False)
    # the robot the model is built on when it is not robot_name's own: another
    # robot of robots.toml or a robot file (v15 identify's); robot_name stays
    # the robot the controller and the setpoint files name
    model_robot: str | None = None

    @property
    def robot(self):
        if self.model_robot:
            return resolve_robot(self.model_robot)
        return load_robot(self.robot_name)

    def with_robot(self, spec) -> "Problem":
        """This problem with its model built on ``spec`` (a robot of robots.toml
        or a robot file; ``None`` or the problem's own robot: unchanged). The
        robot must drive the same joints with the same controller."""

        if spec is None or str(spec) == self.robot_name:
            return self
        robot = resolve_robot(spec)
        if getattr(robot, "n_joints", 0) != self.n_joints:
            raise ProblemError(f"robot {str(spec)!r}: {getattr(robot, 'n_joints', 0)} joints, "
                               f"problem {self.name!r} has {self.n_joints}")
        base = load_robot(self.robot_name)
        same = getattr(base, "amplifier", None) == getattr(robot, "amplifier", None)
        if hasattr(base, "drives"):
            same = same and np.array_equal(base.drives.motor_to_joint, robot.drives.motor_to_joint)
        if not same:
            raise ProblemError(f"robot {str(spec)!r}: its transmission or servo amplifier is not "
                               f"robot {self.robot_name!r}'s, whose controller the problem runs")
        path = Path(str(spec))
        model = str(path.resolve()) if path.is_file() else str(spec)
        return dataclasses.replace(self, model_robot=model, _models={})

    @property
    def n_joints(self) -> int:
        return self.q_start.size

    @property
    def free_time(self) -> bool:
        return self.time_mode == "free"

    # ---- initial trajectories ----

    def initial_time_domain(self, kind: str | None = None) -> TimeDomainTrajectory:
        """The initial knot spline of the given kind (default: the problem's);
        missing knot slopes come from the C2 cubic through the knots, so every
        kind starts from the same curve when the file gives only values."""
        kind = kind or self.representation
        w = self.time_initial
        slopes = self.knot_slopes
        if slopes is None:
            slopes = c2_slopes(self.knots, self.knot_values, w * self.qd_start, w * self.qd_end)
        else:
            slopes = slopes.copy()
            slopes[0], slopes[-1] = w * self.qd_start, w * self.qd_end
        return TimeDomainTrajectory(build_spline(kind, self.knots, self.knot_values, slopes), w)

    def initial_phase(self) -> PhaseTrajectory:
        if self.phase_vertices is None:
            raise ProblemError(f"{self.source}: [phase]: the problem has no phase-space vertices")
        curves = tuple(PhaseCurve.from_vertices(v, self.axis_fraction, self.points_per_segment)
                       for v in self.phase_vertices)
        return PhaseTrajectory(curves, None if self.free_time else self.time_initial)

    # ---- cost ----

    def energy_model(self):
        """The problem's energy model (built once, reused)."""
        if "model" not in self._models:
            self._models["model"] = _make_model(self)
        return self._models["model"]

    def close(self) -> None:
        model = self._models.pop("model", None)
        if model is not None and hasattr(model, "close"):
            model.close()

    def evaluate(self, trajectory) -> Evaluation:
        """Cost of a trajectory: the objective (energy, or motion time) plus
        the active barrier and penalty terms; inadmissible trajectories get
        the penalties' inadmissible cost."""
        omega = float(trajectory.duration)
        problems = trajectory.problems() if hasattr(trajectory, "problems") else []
        if not problems and omega > 0 and math.isfinite(omega):
            problems = self.constraints.problems(trajectory)
        if omega <= 0 or not math.isfinite(omega) or problems:
            reason = problems[0] if problems else f"motion time {omega} s is not positive"
            result = EnergyResult(None, False, omega, self.quantity, float("inf"), self.limit,
                                  {}, reason)
            cost, terms = self.penalties.cost(None, 0.0, self.limit, omega, self.free_time, False)
            return Evaluation(cost, None, result, terms, False, reason)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            result = self.energy_model().evaluate(trajectory)
        overflow = [k for k, v in (("energy_J", result.energy_J), ("peak", result.peak))
                    if v is not None and not math.isfinite(float(v))]
        if overflow:
            # an evaluation that overflows is inadmissible, with its reason
            reason = (f"the energy model overflowed ({overflow[0]} = {getattr(result, overflow[0])}"
                      f" for a motion time of {omega:g} s)")
            result = EnergyResult(None, False, omega, self.quantity, float("inf"), self.limit,
                                  {}, reason)
            cost, terms = self.penalties.cost(None, 0.0, self.limit, omega, self.free_time, False)
            return Evaluation(cost, None, result, terms, False, reason)
        objective = omega if self.objective == "time" else result.energy_J
        cost, terms = self.penalties.cost(objective, result.peak, self.limit, omega,
                                          self.free_time, result.admissible,
                                          result.figures.get("end_excess", 0.0))
        admissible = result.admissible and cost < self.penalties.inadmissible_cost
        reason = result.reason
        if reason is None and not admissible:
            reason = f"outside a barrier ({', '.join(k for k, v in terms.items() if v == float('inf'))})"
        return Evaluation(cost, objective, result, terms, admissible, reason)

    @property
    def constraints(self) -> Constraints:
        """The problem's one set of constraints (:mod:`planner.constraints`)."""
        if "constraints" not in self._models:
            self._models["constraints"] = constraints_of(self)
        return self._models["constraints"]

    def header(self) -> dict:
        """What a setpoint file records about the problem."""
        extra = {"model_robot": self.model_robot} if self.model_robot else {}
        return {"name": self.name, "source": self.source, "robot": self.robot_name, **extra,
                "objective": self.objective, "energy_model": self.energy.model,
                "time_mode": self.time_mode, "time_initial_s": self.time_initial}


def _make_model(p: Problem):
    e = p.energy
    if e.model == "inverse":
        return InverseDynamicsModel(p.robot, e.samples, e.measure, e.include_quiescent,
                                    p.quantity, p.limit)
    if e.model == "single-link":
        return SingleLinkModel(p.robot, e.actuator, e.samples, p.limit)

    overrides = {} if e.plant_step is None else {"step_size": e.plant_step}
    return ClosedLoopModel(p.robot, PiGains(period=e.period), e.settle_s, overrides)


# ---------------------------------------------------------------- loading


def load_problem(name_or_path: str | Path) -> Problem:
    """A built-in problem by name, or a problem file by path."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        builtin = BUILTIN_DIR / f"{name_or_path}.toml"
        if not builtin.exists():
            raise ProblemError(f"no problem {str(name_or_path)!r}: not a file, and the "
                               f"built-in problems are {', '.join(builtin_problems())}")
        path = builtin
    if not path.exists():
        raise ProblemError(f"problem file {str(path)!r} does not exist")
    text = read_text_file(path, MAX_TEXT, "a problem file", ProblemError)
    return parse_problem(text, str(path))


def parse_problem(text: str, source: str = "<problem>") -> Problem:
    """Parse and validate a problem file's text; ProblemError names the field."""
    if len(text) > MAX_TEXT:
        raise ProblemError(f"{source}: {len(text)} characters, more than a problem file may "
                           f"hold ({MAX_TEXT})")
    doc = parse_toml(text, source, ProblemError)
    top = _Fields(source, doc, "")

    pt = top.table("problem", required=True)
    name = pt.string("name")
    description = pt.string("description", "")
    robot_name = pt.string("robot")
    model_robot = None
    if robot_name not in robot_names():
        # a robot file (v15 identify's), relative to the problem file's folder
        here = Path(source).parent if Path(source).is_file() else None
        try:
            robot = resolve_robot(robot_name, here)
        except UserError as exc:
            known = ", ".join(map(repr, robot_names()))
            pt.fail("robot", f"{robot_name!r} is not one of {known}, nor a robot file ({exc})")
        path = Path(robot_name) if here is None or Path(robot_name).is_absolute() \
            else here / robot_name
        model_robot, robot_name = str(path.resolve()), controller_robot(robot)
    try:
        robot = load_robot(robot_name) if model_robot is None else robot
    except ParameterError as exc:
        pt.fail("robot", str(exc))
    if model_robot is None and controller_robot(robot) != robot_name:
        # a variant of a station's robot (v15-improved-friction): modelled as
        # itself, its setpoint files for the station's controller (v15)
        model_robot, robot_name = robot_name, controller_robot(robot)
    objective = pt.string("objective", "energy", choices=OBJECTIVES)
    pt.done()
    J = robot.n_joints

    def state(key):
        t = top.table(key, required=True)
        q = t.array("q", (J,))
        qd = t.array("qd", (J,), None)
        t.done()
        return q, (np.zeros(J) if qd is None else qd)

    q_start, qd_start = state("start")
    q_end, qd_end = state("end")
    for key, q, qd in (("start", q_start, qd_start), ("end", q_end, qd_end)):
        where = top.table(key)
        if np.abs(q).max() > BOUNDS["angle"]:
            where.fail("q", f"{q.tolist()}: an angle beyond +-{BOUNDS['angle']:g} rad")
        if np.abs(qd).max() > BOUNDS["speed"]:
            where.fail("qd", f"{qd.tolist()}: a speed beyond +-{BOUNDS['speed']:g} rad/s")
        postures = {} if isinstance(robot, SingleLinkArm) else robot.postures
        if "joint_min" in postures and "joint_max" in postures:
            lo, hi = np.asarray(postures["joint_min"]), np.asarray(postures["joint_max"])
            out = np.nonzero((q < lo) | (q > hi))[0]
            if out.size:
                j = int(out[0])
                where.fail("q", f"joint {j + 1} = {q[j]:g} rad is outside the robot's range "
                                f"[{lo[j]:g}, {hi[j]:g}] rad")

    tt = top.table("time", required=True)
    time_mode = tt.string("mode", choices=TIME_MODES)
    time_initial = tt.number("initial", positive=True, minimum=BOUNDS["time"][0],
                             maximum=BOUNDS["time"][1])
    tt.done()

    et = top.table("energy", required=True)
    model = et.string("model", choices=ENERGY_MODELS)

    energy = EnergySpec(
        model=model,
        samples=et.integer("samples", 401, minimum=3, maximum=BOUNDS["samples"]),
        measure=et.string("measure", "supply", choices=MEASURES),
        include_quiescent=et.boolean("include_quiescent", False),
        actuator=et.string("actuator", "B2", choices=ACTUATORS),
        period=et.number("period", 0.01, minimum=0.001, maximum=1.0),
        settle_s=et.number("settle_s", None, minimum=0.0, maximum=MAX_SETTLE_S),
        plant_step=et.number("plant_step", None, minimum=1.0e-5, maximum=0.1),
    )
    et.done()
    single = isinstance(robot, SingleLinkArm)
    if single != (model == "single-link"):
        et.fail("model", f"{model!r} does not fit robot {robot_name!r}"
                + (" (use 'single-link')" if single else ""))
    if model == "closed-loop" and getattr(robot, "amplifier", None) is None:
        et.fail("model", f"robot {robot_name!r} has no servo amplifier to close the loop with")
    if objective == "time" and model == "single-link" and energy.actuator != "A1":
        pass  # minimum time with any actuator is allowed; A1 is the reference case

    lt = top.table("limits")
    if single:
        default_q, default_limit = "torque", robot.tau_max
    else:
        default_q = "current" if model == "closed-loop" else default_quantity(robot)
        default_limit = None
    quantity = lt.string("quantity", default_q, choices=LIMITED_QUANTITIES)
    if single and quantity != "torque":
        lt.fail("quantity", "the single-link arm limits torque only")
    if default_limit is None:
        d = robot.drives
        default_limit = float(np.min(d.tau_max)) if quantity == "torque" else float(d.i_max)
    if model == "closed-loop" and quantity != "current":
        lt.fail("quantity", "the closed-loop model limits the armature current")
    limit = lt.number("value", float(default_limit), positive=True, maximum=BOUNDS["limit"])
    joint_range = None
    postures = {} if single else robot.postures
    if lt.boolean("joint_range", "joint_min" in postures and "joint_max" in postures):
        if "joint_min" not in postures or "joint_max" not in postures:
            lt.fail("joint_range", f"robot {robot_name!r} has no joint_min/joint_max")
        joint_range = (np.asarray(postures["joint_min"], float),
                       np.asarray(postures["joint_max"], float))
    joint_speed = lt.array("joint_speed", (J,), None)
    if joint_speed is not None and np.any(joint_speed <= 0):
        lt.fail("joint_speed", "speed limits must be positive")
    lt.done()

    pe = top.table("penalties")
    penalties = Penalties(
        barrier=pe.boolean("E1", True),
        C1=pe.number("C1", 1.0e6, positive=True, maximum=BOUNDS["weight"]),
        positive_time=pe.boolean("E2", time_mode == "free"),
        C2=pe.number("C2", 1.0e10, positive=True, maximum=BOUNDS["weight"]),
        late_arrival=pe.boolean("E3", False),
        t_p=pe.number("t_p", None, positive=True, minimum=BOUNDS["time"][0],
                      maximum=BOUNDS["time"][1]),
        K3=pe.number("K3", 0.0, minimum=0.0, maximum=BOUNDS["weight"]),
        inadmissible_cost=pe.number("inadmissible_cost", 1.0e9, positive=True,
                                    maximum=BOUNDS["weight"]),
    )
    if penalties.late_arrival and penalties.t_p is None:
        pe.fail("t_p", "missing (E3 = true needs the penalty time)")
    pe.done()

    tol = top.table("tolerances")
    tolerances = Tolerances(
        epsilon=tol.number("epsilon", 0.01, positive=True, maximum=BOUNDS["weight"]),
        delta=tol.number("delta", 0.01, positive=True, maximum=BOUNDS["weight"]),
        xtol=tol.number("xtol", 1.0e-4, positive=True, maximum=1.0),
        max_interior=tol.integer("max_interior", 7, minimum=1, maximum=1000),
        max_evaluations=tol.integer("max_evaluations", 20000, minimum=1,
                                    maximum=BOUNDS["evaluations"]),
    )
    tol.done()

    td = top.table("time_domain", required=True)
    representation = td.string("representation", "c2", choices=KINDS)
    knots = td.array("knots", (None,))
    if knots.size < 2:
        td.fail("knots", "need at least the two end knots")
    if knots[0] != 0.0 or knots[-1] != 1.0 or np.any(np.diff(knots) <= 0):
        td.fail("knots", "scaled times must increase strictly from 0.0 to 1.0")
    values = td.array("values", (knots.size, J))
    if not np.allclose(values[0], q_start, atol=1e-9):
        td.fail("values", f"first row {values[0].tolist()} differs from [start].q")
    if not np.allclose(values[-1], q_end, atol=1e-9):
        td.fail("values", f"last row {values[-1].tolist()} differs from [end].q")
    slopes = td.array("slopes", (knots.size, J), None)
    td.done()

    ph = top.table("phase")
    axis_fraction = ph.number("axis_fraction", 0.5, positive=True, maximum=1.0)
    pps = ph.integer("points_per_segment", 64, minimum=4, maximum=BOUNDS["samples"])
    joints = ph.get("joint", None)
    phase = None
    if joints is not None:
        if not isinstance(joints, list) or len(joints) != J:
            ph.fail("joint", f"expected {J} [[phase.joint]] tables, one per joint")
        phase = []
        for j, jt in enumerate(joints):
            f = _Fields(source, jt if isinstance(jt, dict) else {}, f"phase.joint[{j + 1}]")
            v = f.array("vertices", (None, 2))
            f.done()
            if v.shape[0] < 2:
                f.fail("vertices", "need at least a start and an end vertex")
            if not np.allclose(v[0], [q_start[j], qd_start[j]], atol=1e-9):
                f.fail("vertices", f"first vertex {v[0].tolist()} is not the start state")
            if not np.allclose(v[-1], [q_end[j], qd_end[j]], atol=1e-9):
                f.fail("vertices", f"last vertex {v[-1].tolist()} is not the end state")
            try:
                curve = PhaseCurve.from_vertices(v, axis_fraction, pps)
            except ValueError as exc:
                f.fail("vertices", str(exc))
            bad = curve.problems()
            if bad:
                f.fail("vertices", f"not a valid motion: {bad[0]}")
            phase.append(v)
        phase = tuple(phase)
    ph.done()
    top.done()

    return Problem(
        name=name, description=description, source=source, text=text,
        robot_name=robot_name, objective=objective, q_start=q_start, qd_start=qd_start,
        q_end=q_end, qd_end=qd_end, time_mode=time_mode, time_initial=time_initial,
        energy=energy, quantity=quantity, limit=limit, penalties=penalties,
        tolerances=tolerances, representation=representation, knots=knots,
        knot_values=values, knot_slopes=slopes, phase_vertices=phase,
        axis_fraction=axis_fraction, points_per_segment=pps, joint_range=joint_range,
        joint_speed=joint_speed, model_robot=model_robot,
    )
