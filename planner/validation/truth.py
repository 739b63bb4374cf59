"""The "truth" plant a validation run executes on: the robot as it really is,
which may differ from the model the planner used (as the real V15 differed
from its model).

- ``nominal``: the planner's own model (robot ``v15``);
- ``mismatch``: robot ``v15-mismatch`` of robots.toml - link 3 of 28.5 kg
  (the source's element-by-element estimate) instead of 39.9 kg, and the
  improved friction model of plant.md;
- a TOML file: a robot table in the format of robots.toml, written at the
  top level of the file, starting from ``base`` (default ``"v15"``) and
  overriding keys table by table::

      base = "v15"
      description = "link 3 a little heavier"
      [links]
      mass = [52.3, 18.3, 42.0]
      [friction]
      use_improved = true

The controller keeps the nominal robot (its gains, transmission and I/O
figures); only the plant FMU's parameters change. :class:`Truth` carries
both the robot (for an in-process plant) and the FMU parameters that differ
from the nominal ones (``overrides``, for the hardware process).

>>> t = load_truth("mismatch")
>>> t.name, t.overrides["link_mass[3]"], t.overrides["improved_friction"]
('mismatch', 28.5, True)
>>> load_truth("nominal").overrides
{}
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from plant_fmu.variables import parameter_values, variable_table
from robot_model import parameters as P
from robot_model.parameters import io_owner, load_robot, robot_names
from v15base.errors import UserError
from v15base.text_file import parse_toml, read_text_file

__all__ = ["NOMINAL_ROBOT", "TRUTHS", "Truth", "load_truth"]

NOMINAL_ROBOT = "v15"
MAX_TEXT = 1024 * 1024          # bytes of a truth or robot file
TRUTHS = {"nominal": "v15", "mismatch": "v15-mismatch"}
# tables of a truth file: what the plant FMU takes (not the I/O hardware or postures)
PLANT_TABLES = ("kinematics", "links", "drives", "amplifier", "friction", "simulation")
TOP_KEYS = ("base", "description", "gravity")


@dataclass(frozen=True)
class Truth:
    """A truth plant: ``robot`` (a plant_fmu Robot) and ``overrides`` (FMU
    parameters that differ from the nominal robot's)."""

    name: str
    robot: object
    overrides: dict = field(default_factory=dict)
    source: str = ""

    def describe(self) -> str:
        if not self.overrides:
            return f"{self.name} (the planner's model)"
        items = ", ".join(f"{k} = {v}" for k, v in list(self.overrides.items())[:6])
        more = len(self.overrides) - 6
        return f"{self.name} ({items}{f', +{more} more' if more > 0 else ''})"


def _fmu_differences(robot) -> dict:
    """FMU parameters of ``robot`` that differ from the nominal robot's (the
    start posture is the run's, not the robot's)."""
    zero = (0.0, 0.0, 0.0)
    nominal = parameter_values(load_robot(NOMINAL_ROBOT), zero, zero)
    mine = parameter_values(robot, zero, zero)
    bounds = {v.name: (v.minimum, v.maximum) for v in variable_table()}
    out = {}
    for name, value in mine.items():
        if name.startswith(("q_start", "qd_start")) or nominal.get(name) == value:
            continue
        lo, hi = bounds.get(name, (None, None))
        if not isinstance(value, bool) and ((lo is not None and value < lo)
                                            or (hi is not None and value > hi)):
            raise UserError(f"truth {robot.name!r}: FMU parameter {name} = {value:g} is outside "
                            f"its range [{lo:g}, {hi:g}]")
        out[name] = value
    return out


def _check_table(source: str, table: dict, base: dict) -> None:
    """Every key of the truth file must exist in the base robot: a typo is an
    error, not silently ignored."""
    for key, value in table.items():
        if key in TOP_KEYS:
            continue
        if key not in PLANT_TABLES:
            allowed = ", ".join(TOP_KEYS + PLANT_TABLES)
            raise UserError(f"{source}: [{key}]: not a table of the plant (allowed: {allowed})")
        if not isinstance(value, dict):
            raise UserError(f"{source}: [{key}]: expected a table")
        known = base.get(key, {})
        for k in value:
            if k not in known:
                raise UserError(f"{source}: [{key}].{k}: unknown key (known: "
                                f"{', '.join(sorted(known))})")


def _from_file(path: Path) -> Truth:
    try:
        doc = parse_toml(read_text_file(path, MAX_TEXT, "a truth file"), path)
    except UserError as exc:
        raise UserError(f"truth file {exc}") from None
    base_name = doc.get("base", NOMINAL_ROBOT)
    if not isinstance(base_name, str):
        raise UserError(f"truth file {path}: base: expected a robot name, got {base_name!r}")
    try:
        merged = P.robot_table(base_name)
    except P.ParameterError as exc:
        raise UserError(f"truth file {path}: base: {exc}") from None
    if getattr(P.load_robot(base_name), "n_joints", 0) != 3:
        raise UserError(f"truth file {path}: base {base_name!r} is not a three-joint arm")
    _check_table(str(path), doc, merged)
    name = f"file:{path.name}"
    try:
        robot = P.derived_robot(name, base_name, {k: v for k, v in doc.items() if k != "base"})
    except P.ParameterError as exc:
        raise UserError(f"truth file {path}: {exc}") from None
    return Truth(name, robot, _fmu_differences(robot), str(path))


def load_truth(spec: str) -> Truth:
    """``nominal``, ``mismatch`` or a TOML file (see the module text); a
    UserError names what is wrong."""
    if not isinstance(spec, str) or not spec:
        raise UserError(f"truth {spec!r}: expected nominal, mismatch or a file")
    if spec in TRUTHS:
        robot = load_robot(TRUTHS[spec])
        return Truth(spec, robot, _fmu_differences(robot), f"robots.toml [robots.{TRUTHS[spec]}]")
    if spec in robot_names() and io_owner(spec) == NOMINAL_ROBOT and spec != NOMINAL_ROBOT:
        # a variant of the station's robot in robots.toml (v15-improved-friction): the plant
        # a problem on it was planned for
        robot = load_robot(spec)
        return Truth(spec, robot, _fmu_differences(robot), f"robots.toml [robots.{spec}]")
    path = Path(spec)
    if not path.exists():
        raise UserError(f"truth {spec!r}: not nominal or mismatch (nor a V15 variant of "
                        "robots.toml), and no such file")
    truth = _from_file(path)
    for k, v in truth.overrides.items():
        if isinstance(v, float) and not math.isfinite(v):
            raise UserError(f"truth file {path}: {k} is not finite")
    return truth
