"""The robots' parameters, read from their one home ``robots.toml``.

Every component (FMU generator, pinocchio model, controller, I/O emulator,
planner) takes its figures from here.

>>> robot = load_robot("v15")
>>> float(robot.links.mass[2])
39.9
>>> float(load_robot("v15-mismatch").links.mass[2])
28.5
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from v15base.errors import UserError
from v15base.toml_fields import Fields

__all__ = [
    "Amplifier",
    "Drives",
    "Friction",
    "Kinematics",
    "Links",
    "MoveEndRule",
    "ParameterError",
    "ROBOTS_TOML",
    "Robot",
    "RobotFields",
    "SingleLinkArm",
    "derived_robot",
    "io_owner",
    "load_robot",
    "robot_lineage",
    "robot_names",
    "robot_section",
    "robot_table",
]

ROBOTS_TOML = Path(__file__).with_name("robots.toml")


class ParameterError(UserError, ValueError):
    """A robot description is missing a field or holds a value out of range."""


class RobotFields(Fields):
    """A table of robots.toml, named as in the file: ``robots.v15.drives.K_m``;
    its arrays are read-only, their shapes written as numpy writes them."""

    def __init__(self, table, where: str) -> None:
        super().__init__("", table, where, ParameterError, sep=".")

    def shape_text(self, shape) -> str:
        return str(tuple(shape))

    def array(self, key: str, shape: tuple, default=...) -> np.ndarray:
        value = super().array(key, shape, default)
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
        return value

    def child(self, table: dict, key: str) -> "RobotFields":
        return RobotFields(table, self.name(key))


def inertia_matrix(six: np.ndarray) -> np.ndarray:
    """[Ixx, Iyy, Izz, Ixy, Ixz, Iyz] -> symmetric 3x3 tensor."""
    xx, yy, zz, xy, xz, yz = six
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


@dataclass(frozen=True)
class Kinematics:
    joint_xyz: np.ndarray  # (3, 3) translation parent -> joint frame
    joint_rpy: np.ndarray  # (3, 3) rotation parent -> joint frame
    tool_xyz: np.ndarray   # (3,) tool point in body frame 3


@dataclass(frozen=True)
class Links:
    mass: np.ndarray      # (3,)
    com: np.ndarray       # (3, 3)
    inertia: np.ndarray   # (3, 6) about the mass centre, body axes

    def inertia_tensor(self, k: int) -> np.ndarray:
        return inertia_matrix(self.inertia[k])


@dataclass(frozen=True)
class Drives:
    amplifier: str            # "pwm" or "linear"
    R_a: np.ndarray
    R_Tr: np.ndarray
    K_m: np.ndarray
    J_a: np.ndarray
    V_cc: float
    I_quiescent: float
    i_max: float
    tau_max: np.ndarray       # motor torque limit (N m)
    motor_to_joint: np.ndarray  # (3, 3): q = T @ motor_angle
    braked_joints: tuple[bool, bool, bool]

    @property
    def joint_to_motor(self) -> np.ndarray:
        return np.linalg.inv(self.motor_to_joint)


@dataclass(frozen=True)
class Amplifier:
    K_P: float
    K_tach: float
    K_SF: float
    v_in_max: float


@dataclass(frozen=True)
class Friction:
    tau_mu: np.ndarray
    K_f: np.ndarray
    K_f2: np.ndarray
    improved_tau_mu: np.ndarray
    improved_K_f: np.ndarray
    improved_K_f2: np.ndarray
    use_improved: bool
    stiction_band: float

    def active(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tau_mu, K_f, K_f2) of the model in use."""
        if self.use_improved:
            return self.improved_tau_mu, self.improved_K_f, self.improved_K_f2
        return self.tau_mu, self.K_f, self.K_f2

    def torque(self, omega: np.ndarray) -> np.ndarray:
        """Sliding friction torque on the motor shafts (opposes motion)."""
        tau_mu, K_f, K_f2 = self.active()
        omega = np.asarray(omega, dtype=float)
        s = np.sign(omega)
        return tau_mu * s + K_f * omega + K_f2 * omega * omega * s


@dataclass(frozen=True)
class MoveEndRule:
    """When a move has ended (robots.toml ``[robots.NAME.move_end]``,
    docs/validation.md): every joint within ``position_tol_rad`` of its goal
    and below ``speed_tol_rad_s``, for ``dwell_s`` before the energy window
    ends; the window is the nominal motion time plus ``settle_s``."""

    position_tol_rad: float
    speed_tol_rad_s: float
    dwell_s: float
    settle_s: float


@dataclass(frozen=True)
class Robot:
    """A three-joint arm of the V15's structure with its drives."""

    name: str
    description: str
    gravity: np.ndarray
    kinematics: Kinematics
    links: Links
    drives: Drives
    friction: Friction
    amplifier: Amplifier | None = None
    step_size: float = 1.0e-3
    postures: dict[str, np.ndarray] = field(default_factory=dict)
    io_robot: str = ""          # a derived robot: the robots.toml robot of its I/O hardware
    move_end: MoveEndRule | None = None

    n_joints = 3

    @property
    def joint_min(self) -> np.ndarray:
        return self.postures["joint_min"]

    @property
    def joint_max(self) -> np.ndarray:
        return self.postures["joint_max"]


@dataclass(frozen=True)
class SingleLinkArm:
    """1 m link with a point mass at its tip, zero gravity, direct drive."""

    name: str
    description: str
    point_mass: float
    length: float
    tau_max: float

    n_joints = 1

    @property
    def inertia(self) -> float:
        return self.point_mass * self.length**2


@lru_cache(maxsize=1)
def _raw_tables() -> dict:
    with ROBOTS_TOML.open("rb") as fh:
        return tomllib.load(fh)["robots"]


def robot_names() -> list[str]:
    return list(_raw_tables())


def robot_lineage(name: str) -> tuple[str, ...]:
    """The robot and the robots it starts from (``base``), nearest first:
    ``("v15-mismatch", "v15")``."""
    tables, chain = _raw_tables(), [name]
    if name not in tables:
        raise ParameterError(f"unknown robot {name!r}; known: {', '.join(tables)}")
    while (base := tables[chain[-1]].get("base")) is not None:
        if base in chain or base not in tables:
            raise ParameterError(f"robot {chain[-1]!r}: base {base!r} is unknown or circular")
        chain.append(base)
    return tuple(chain)


def io_owner(name: str) -> str:
    """The robot of ``name``'s lineage whose own table holds the I/O hardware
    (``io``): the station ``name`` runs on, whose controller executes its
    setpoint files (``v15-improved-friction`` -> ``v15``); ``name`` itself
    when none does.

    >>> io_owner("v15-mismatch"), io_owner("three-link")
    ('v15', 'three-link')
    """
    tables = _raw_tables()
    return next((n for n in robot_lineage(name) if "io" in tables[n]), name)


def robot_section(name: str, section: str) -> dict:
    """A copy of the table [robots.NAME.SECTION] (after ``base`` merging), for a
    component that parses its own section (the I/O emulator reads ``io``)."""
    table = _merged(name)
    if not isinstance(table.get(section), dict):
        raise ParameterError(f"robots.{name}.{section}: missing")
    return copy.deepcopy(table[section])


def _merged(name: str, seen: tuple[str, ...] = ()) -> dict:
    tables = _raw_tables()
    if name not in tables:
        raise ParameterError(f"unknown robot {name!r}; known: {', '.join(tables)}")
    if name in seen:
        raise ParameterError(f"robot {name!r}: circular 'base'")
    own = copy.deepcopy(tables[name])
    base_name = own.pop("base", None)
    if base_name is None:
        return own
    return _overlay(_merged(base_name, seen + (name,)), own)


def _overlay(base: dict, own: dict) -> dict:
    """robots.toml's ``base``: ``own``'s tables update ``base``'s key by key,
    other values replace them."""
    for key, value in own.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            base[key].update(value)
        else:
            base[key] = value
    return base


def robot_table(name: str) -> dict:
    """The named robot's table with its ``base`` merged in (a copy)."""
    return _merged(name)


def derived_robot(name: str, base: str, overrides: dict) -> "Robot":
    """A three-joint robot called ``name``: robot ``base``'s table with
    ``overrides`` laid over it as robots.toml's own ``base`` does (a truth
    plant of planner/validation); ParameterError names what is wrong."""
    try:
        robot = _build_robot(name, _overlay(_merged(base), copy.deepcopy(overrides)))
    except (AttributeError, TypeError, ValueError, OverflowError, np.linalg.LinAlgError) as exc:
        if isinstance(exc, ParameterError):
            raise
        # a table of the wrong shape (a list for a table, a string for a number)
        raise ParameterError(f"robots.{name}: malformed ({type(exc).__name__}: {exc})") from None
    return dataclasses.replace(robot, io_robot=base)


def _build_robot(name: str, t: dict) -> Robot:
    where = f"robots.{name}"
    top = RobotFields(t, where)
    kt = top.table("kinematics")
    kin = Kinematics(
        joint_xyz=kt.array("joint_xyz", (3, 3)),
        joint_rpy=kt.array("joint_rpy", (3, 3)),
        tool_xyz=kt.array("tool_xyz", (3,)),
    )
    lt = top.table("links")
    links = Links(
        mass=lt.array("mass", (3,)),
        com=lt.array("com", (3, 3)),
        inertia=lt.array("inertia", (3, 6)),
    )
    if np.any(links.mass < 0):
        raise ParameterError(f"{where}.links.mass: negative")
    for k in range(3):
        if np.any(np.linalg.eigvalsh(links.inertia_tensor(k)) < -1e-12):
            raise ParameterError(f"{where}.links.inertia[{k}]: not positive semi-definite")
    dt = top.table("drives")
    amp_kind = dt.string("amplifier", "pwm", choices=("pwm", "linear"))
    K_m = dt.array("K_m", (3,))
    i_max = dt.number("i_max", minimum=0.0)
    tau_max = dt.array("tau_max", (3,), None)
    T = dt.array("motor_to_joint", (3, 3))
    if abs(np.linalg.det(T)) < 1e-15:
        dt.fail("motor_to_joint", "singular")
    drives = Drives(
        amplifier=amp_kind,
        R_a=dt.array("R_a", (3,)),
        R_Tr=dt.array("R_Tr", (3,)),
        K_m=K_m,
        J_a=dt.array("J_a", (3,)),
        V_cc=dt.number("V_cc", minimum=0.0),
        I_quiescent=dt.number("I_quiescent", minimum=0.0),
        i_max=i_max,
        tau_max=K_m * i_max if tau_max is None else tau_max,
        motor_to_joint=T,
        braked_joints=tuple(dt.booleans("braked_joints", 3, [False, False, False])),
    )
    ft = top.table("friction")
    base = {k: ft.array(k, (3,)) for k in ("tau_mu", "K_f", "K_f2")}
    improved = {f"improved_{k}": ft.array(f"improved_{k}", (3,), base[k])
                for k in ("tau_mu", "K_f", "K_f2")}
    friction = Friction(
        **base,
        **improved,
        use_improved=ft.boolean("use_improved", False),
        stiction_band=ft.number("stiction_band", minimum=0.0),
    )
    amplifier = None
    if "amplifier" in t:
        at = top.table("amplifier")
        amplifier = Amplifier(**{k: at.number(k, minimum=0.0)
                                 for k in ("K_P", "K_tach", "K_SF", "v_in_max")})
    move_end = None
    if "move_end" in t:
        mt = top.table("move_end")
        move_end = MoveEndRule(
            position_tol_rad=mt.number("position_tol_rad", positive=True, maximum=1.0),
            speed_tol_rad_s=mt.number("speed_tol_rad_s", positive=True, maximum=10.0),
            dwell_s=mt.number("dwell_s", minimum=0.0, maximum=60.0),
            settle_s=mt.number("settle_s", minimum=0.0, maximum=60.0))   # planner.move_end.MAX_SETTLE_S
        if move_end.dwell_s > move_end.settle_s:
            mt.fail("dwell_s", f"{move_end.dwell_s:g} s is longer than the settling allowance "
                               f"settle_s = {move_end.settle_s:g} s")
        mt.done()
    step = RobotFields(t.get("simulation", {"step_size": 1e-3}), f"{where}.simulation").number(
        "step_size", minimum=1e-6)
    postures = {
        k: np.asarray(v, dtype=float) for k, v in t.get("postures", {}).items()
    }
    return Robot(
        name=name,
        description=t.get("description", ""),
        gravity=top.array("gravity", (3,)),
        kinematics=kin,
        links=links,
        drives=drives,
        friction=friction,
        amplifier=amplifier,
        step_size=step,
        postures=postures,
        move_end=move_end,
    )


@lru_cache(maxsize=None)
def load_robot(name: str = "v15") -> Robot | SingleLinkArm:
    """The named robot of robots.toml (v15, v15-mismatch, three-link, single-link)."""
    t = _merged(name)
    if t.get("joints", 3) == 1:
        arm = RobotFields(t, f"robots.{name}")
        return SingleLinkArm(
            name=name,
            description=t.get("description", ""),
            point_mass=arm.number("point_mass", minimum=0.0),
            length=arm.number("length", minimum=0.0),
            tau_max=arm.number("tau_max", minimum=0.0),
        )
    return _build_robot(name, t)
