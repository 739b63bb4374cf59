"""The plant FMU's variables: one table, from which the C header of value
references and default values and the modelDescription.xml are generated, and
from which a robot's parameters are turned into FMU start values.

Structured names (``q[1]``, ``link_com[2,3]``) follow FMI 2.0's
``variableNamingConvention="structured"``; indices are 1-based.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Iterator

__all__ = [
    "STATES",
    "Variable",
    "bool_variables",
    "parameter_values",
    "real_variables",
    "variable_table",
]


@dataclass(frozen=True)
class Variable:
    name: str            # FMI structured name
    c_name: str          # identifier of its value reference in C (VR_<c_name>)
    type: str            # "Real" or "Boolean"
    causality: str       # parameter | input | output | local
    variability: str     # fixed | tunable | continuous | discrete
    description: str
    unit: str = ""
    start: float | bool | None = None
    minimum: float | None = None
    maximum: float | None = None
    initial: str | None = None
    derivative_of: str | None = None  # name of the state this is the derivative of
    source: str | None = None         # dotted path into Robot for parameter_values()


def _idx(base: str, *i: int) -> tuple[str, str]:
    name = f"{base}[{','.join(str(k) for k in i)}]"
    c = base + "".join(f"_{k}" for k in i)
    return name, c.replace("(", "_").replace(")", "")


# Continuous states of the Model Exchange interface, in state-vector order.
STATES = (
    [f"motor_angle[{k}]" for k in (1, 2, 3)]
    + [f"motor_speed[{k}]" for k in (1, 2, 3)]
    + [f"energy[{k}]" for k in (1, 2, 3)]
    + ["energy_dissipated", "energy_net", "energy_quiescent", "energy_external"]
)


def _parameters() -> Iterator[Variable]:
    P = dict(causality="parameter", variability="fixed", type="Real", initial="exact")
    for k in (1, 2, 3):
        n, c = _idx("q_start", k)
        yield Variable(n, c, description=f"initial joint {k} angle", unit="rad",
                       minimum=-10.0, maximum=10.0, source=f"@q_start.{k-1}", **P)
    for k in (1, 2, 3):
        n, c = _idx("qd_start", k)
        yield Variable(n, c, description=f"initial joint {k} speed", unit="rad/s",
                       minimum=-10.0, maximum=10.0, source=f"@qd_start.{k-1}", **P)
    for c_ in (1, 2, 3):
        n, c = _idx("gravity", c_)
        yield Variable(n, c, description="gravity vector, base frame", unit="m/s2",
                       minimum=-100.0, maximum=100.0, source=f"gravity.{c_-1}", **P)
    for j in (1, 2, 3):
        for c_ in (1, 2, 3):
            n, c = _idx("joint_xyz", j, c_)
            yield Variable(n, c, description=f"joint {j} placement translation", unit="m",
                           minimum=-10.0, maximum=10.0,
                           source=f"kinematics.joint_xyz.{j-1}.{c_-1}", **P)
    for j in (1, 2, 3):
        for c_ in (1, 2, 3):
            n, c = _idx("joint_rpy", j, c_)
            yield Variable(n, c, description=f"joint {j} placement rotation (roll, pitch, yaw)",
                           unit="rad", minimum=-7.0, maximum=7.0,
                           source=f"kinematics.joint_rpy.{j-1}.{c_-1}", **P)
    for c_ in (1, 2, 3):
        n, c = _idx("tool_xyz", c_)
        yield Variable(n, c, description="tool point in body frame 3", unit="m",
                       minimum=-10.0, maximum=10.0, source=f"kinematics.tool_xyz.{c_-1}", **P)
    # C indexes these as contiguous blocks: all masses, then mass centres, inertias
    for j in (1, 2, 3):
        n, c = _idx("link_mass", j)
        yield Variable(n, c, description=f"link {j} mass", unit="kg", minimum=0.0,
                       maximum=1000.0, source=f"links.mass.{j-1}", **P)
    for j in (1, 2, 3):
        for c_ in (1, 2, 3):
            n, c = _idx("link_com", j, c_)
            yield Variable(n, c, description=f"link {j} mass centre, body frame", unit="m",
                           minimum=-10.0, maximum=10.0, source=f"links.com.{j-1}.{c_-1}", **P)
    for j in (1, 2, 3):
        for m, axes in enumerate(("xx", "yy", "zz", "xy", "xz", "yz"), start=1):
            n, c = _idx("link_inertia", j, m)
            lo = 0.0 if m <= 3 else -1000.0
            yield Variable(n, c, description=f"link {j} inertia I{axes} about the mass centre",
                           unit="kg.m2", minimum=lo, maximum=1000.0,
                           source=f"links.inertia.{j-1}.{m-1}", **P)
    for name, desc, unit, lo, hi in (
        ("R_a", "armature + choke resistance", "Ohm", 0.0, 100.0),
        ("R_Tr", "PWM bridge conduction resistance", "Ohm", 0.0, 100.0),
        ("K_m", "motor torque constant", "N.m/A", 1e-6, 100.0),
        ("J_a", "rotor + wave generator inertia", "kg.m2", 1e-9, 10.0),
        ("tau_mu", "Coulomb friction (base model), motor side", "N.m", 0.0, 100.0),
        ("K_f", "viscous friction (base model), motor side", "N.m.s/rad", 0.0, 100.0),
        ("K_f2", "square friction term (base model), motor side", "N.m.s2/rad2", 0.0, 100.0),
        ("improved_tau_mu", "Coulomb friction (improved model)", "N.m", 0.0, 100.0),
        ("improved_K_f", "viscous friction (improved model)", "N.m.s/rad", 0.0, 100.0),
        ("improved_K_f2", "square friction term (improved model)", "N.m.s2/rad2", 0.0, 100.0),
    ):
        group = "drives" if name in ("R_a", "R_Tr", "K_m", "J_a") else "friction"
        for k in (1, 2, 3):
            n, c = _idx(name, k)
            yield Variable(n, c, description=f"{desc}, drive {k}", unit=unit, minimum=lo,
                           maximum=hi, source=f"{group}.{name}.{k-1}", **P)
    for r in (1, 2, 3):
        for c_ in (1, 2, 3):
            n, c = _idx("motor_to_joint", r, c_)
            yield Variable(n, c, description="transmission: joint speed = matrix * motor speed",
                           unit="rad/rad", minimum=-1.0, maximum=1.0,
                           source=f"drives.motor_to_joint.{r-1}.{c_-1}", **P)
    for name, desc, unit, lo, hi, src in (
        ("V_cc", "supply voltage", "V", 0.0, 1000.0, "drives.V_cc"),
        ("I_quiescent", "bridge no-load current per drive", "A", 0.0, 10.0, "drives.I_quiescent"),
        ("i_max", "armature current limit", "A", 0.0, 1000.0, "drives.i_max"),
        ("amp_K_P", "servo amplifier velocity-loop gain", "V/V", 0.0, 1e4, "amplifier.K_P"),
        ("K_tach", "tachometer feedback after divider", "V.s/rad", 0.0, 10.0, "amplifier.K_tach"),
        ("K_SF", "current command scale", "A/V", 0.0, 1e3, "amplifier.K_SF"),
        ("v_in_max", "amplifier input range (clipped)", "V", 0.0, 100.0, "amplifier.v_in_max"),
        ("stiction_band", "motor speed band treated as stopped", "rad/s", 0.0, 10.0,
         "friction.stiction_band"),
        ("step_size", "internal fixed integration step", "s", 1e-6, 0.01, "step_size"),
    ):
        yield Variable(name, name, description=desc, unit=unit, minimum=lo, maximum=hi,
                       source=src, **P)
    # the world the tool can meet (impedance experiments): defaults = nothing there
    for name, desc, unit, lo, hi, start in (
        ("surface_height", "height of the horizontal surface, base frame", "m", -10.0, 10.0, 0.0),
        ("surface_stiffness", "surface contact stiffness", "N/m", 0.0, 1e8, 1.0e5),
        ("surface_damping", "surface contact damping", "N.s/m", 0.0, 1e6, 500.0),
        ("pad_thickness", "compliant pad on the tool (0: none)", "m", 0.0, 0.1, 0.0),
        ("pad_stiffness", "pad stiffness", "N/m", 0.0, 1e8, 5.0e3),
        ("pad_damping", "pad damping", "N.s/m", 0.0, 1e6, 200.0),
        ("hanging_mass", "dead weight hanging from the tool until released", "kg", 0.0, 100.0,
         0.0),
        ("hanging_release_time", "time the hanging mass is released", "s", 0.0, 1e9, 0.0),
    ):
        yield Variable(name, name, description=desc, unit=unit, minimum=lo, maximum=hi,
                       start=start, **P)


def _inputs() -> Iterator[Variable]:
    for k in (1, 2, 3):
        n, c = _idx("servo_voltage", k)
        yield Variable(n, c, "Real", "input", "continuous",
                       f"servo amplifier {k} input voltage (clipped to +-v_in_max)",
                       unit="V", start=0.0)
    for k in (1, 2, 3):
        n, c = _idx("force_ext", k)
        yield Variable(n, c, "Real", "input", "continuous",
                       "external force on the tool point, base frame", unit="N", start=0.0)


def _outputs() -> Iterator[Variable]:
    O = dict(type="Real", causality="output", variability="continuous", initial="calculated")
    for base, desc, unit in (
        ("q", "joint angle", "rad"),
        ("qd", "joint speed", "rad/s"),
        ("motor_angle", "motor shaft angle", "rad"),
        ("motor_speed", "motor shaft speed", "rad/s"),
        ("current", "armature current", "A"),
        ("motor_torque", "motor torque K_m * current", "N.m"),
        ("energy", "drive energy consumed: integral of the positive part of supply power", "J"),
        ("tip_position", "tool point, base frame", "m"),
        ("contact_force", "force of the surface (and pad) on the tool, base frame", "N"),
        ("tool_force", "total force on the tool point (force_ext + contact + hanging mass)",
         "N"),
    ):
        for k in (1, 2, 3):
            n, c = _idx(base, k)
            deriv = None
            if base == "motor_speed":
                deriv = f"motor_angle[{k}]"
            per_axis = base in ("tip_position", "contact_force", "tool_force")
            yield Variable(n, c, description=f"{desc}, axis {k}" if per_axis else f"{desc} {k}",
                           unit=unit, derivative_of=deriv, **O)
    for name, desc, unit in (
        ("energy_total", "sum of energy[1..3]", "J"),
        ("energy_dissipated", "resistive (i^2 (R_a + R_Tr)) + friction losses", "J"),
        ("energy_net", "integral of supply power, signed (for balance checks)", "J"),
        ("energy_quiescent", "bridge no-load loss V_cc * I_quiescent while powered", "J"),
        ("energy_external", "work done on the arm by the forces at the tool point", "J"),
        ("kinetic_energy", "kinetic energy of links and rotors", "J"),
        ("potential_energy", "gravitational potential energy of the links", "J"),
    ):
        yield Variable(name, name, description=desc, unit=unit, **O)
    for k in (1, 2, 3):
        n, c = _idx("current_peak", k)
        yield Variable(n, c, description=f"largest |armature current| {k} since the start, over "
                       "every integration step (between the communication points too)",
                       unit="A", **O)


def _locals() -> Iterator[Variable]:
    L = dict(type="Real", causality="local", variability="continuous", initial="calculated")
    for k in (1, 2, 3):
        yield Variable(f"der(motor_speed[{k}])", f"der_motor_speed_{k}",
                       description=f"motor {k} acceleration", unit="rad/s2",
                       derivative_of=f"motor_speed[{k}]", **L)
    for k in (1, 2, 3):
        yield Variable(f"der(energy[{k}])", f"der_energy_{k}",
                       description=f"positive part of drive {k} supply power", unit="W",
                       derivative_of=f"energy[{k}]", **L)
    for name, desc in (
        ("energy_dissipated", "dissipated power"),
        ("energy_net", "signed supply power"),
        ("energy_quiescent", "quiescent power"),
        ("energy_external", "power of the forces at the tool point"),
    ):
        yield Variable(f"der({name})", f"der_{name}", description=desc, unit="W",
                       derivative_of=name, **L)


@lru_cache(maxsize=1)
def real_variables() -> tuple[Variable, ...]:
    table = tuple(_parameters()) + tuple(_inputs()) + tuple(_outputs()) + tuple(_locals())
    _check_contiguous(table)
    return table


@lru_cache(maxsize=1)
def bool_variables() -> tuple[Variable, ...]:
    return (
        Variable("servo_enable", "servo_enable", "Boolean", "input", "discrete",
                 "servo power relays closed (amplifiers powered, brakes released)",
                 start=False),
        Variable("surface_enabled", "surface_enabled", "Boolean", "parameter", "fixed",
                 "a horizontal surface at surface_height is there", start=False,
                 initial="exact"),
        Variable("improved_friction", "improved_friction", "Boolean", "parameter", "fixed",
                 "use the improved friction model (adds the square term)", start=False,
                 initial="exact", source="friction.use_improved"),
        *(
            Variable(f"braked_joint[{k}]", f"braked_joint_{k}", "Boolean", "parameter",
                     "fixed", f"joint {k} has a brake held while servo power is off",
                     start=False, initial="exact", source=f"drives.braked_joints.{k-1}")
            for k in (1, 2, 3)
        ),
        Variable("overcurrent", "overcurrent", "Boolean", "output", "discrete",
                 "latched once any armature current reaches i_max", initial="calculated"),
        Variable("brake_engaged", "brake_engaged", "Boolean", "output", "discrete",
                 "brakes holding (servo power off)", initial="calculated"),
    )


def _check_contiguous(table: tuple[Variable, ...]) -> None:
    """The C code indexes arrays as VR_<name>_1 + offset: keep them contiguous."""
    seen: dict[str, int] = {}
    for i, v in enumerate(table):
        base = v.name.split("[")[0]
        if base in seen and seen[base] != i - 1:
            raise AssertionError(f"elements of {base} are not contiguous")
        seen[base] = i


def variable_table() -> tuple[Variable, ...]:
    """All variables in modelDescription order (Reals, then Booleans)."""
    return real_variables() + bool_variables()


def _lookup(robot, path: str, q_start, qd_start):
    parts = path.split(".")
    if parts[0] == "@q_start":
        return float(q_start[int(parts[1])])
    if parts[0] == "@qd_start":
        return float(qd_start[int(parts[1])])
    obj = robot
    for p in parts:
        if obj is None:  # e.g. a robot without a servo amplifier card
            return None
        obj = obj[int(p)] if p.isdigit() else getattr(obj, p)
    return obj.item() if hasattr(obj, "item") else obj


def parameter_values(robot, q_start=None, qd_start=None) -> dict[str, float | bool]:
    """FMU parameter name -> value for a robot (the FMU's own start values for v15).
    Parameters the robot does not have (no amplifier card) are left out."""
    if q_start is None:
        q_start = robot.postures.get("pick_place_start", (0.0, 0.0, 0.0))
    if qd_start is None:
        qd_start = (0.0, 0.0, 0.0)
    out: dict[str, float | bool] = {}
    for v in variable_table():
        if v.causality != "parameter" or v.source is None:
            continue
        value = _lookup(robot, v.source, q_start, qd_start)
        if value is None:
            continue  # the FMU keeps its own start value
        if v.type == "Real":
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"{v.name}: not finite")
        else:
            value = bool(value)
        out[v.name] = value
    return out
