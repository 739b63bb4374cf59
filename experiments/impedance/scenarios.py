"""The impedance experiments of impedance.md as lockstep scenarios: CPU_2's
control cycle with the impedance law, CPU_0's force sensor chain reading the
emulated force board through the register protocol, and the plant with its
contact environment - deterministic, in virtual time.

| scenario | world | event at ``t_event`` | law defaults |
| --- | --- | --- | --- |
| step-force | a weight of ``step_N`` hangs from the tool | released | m 20, b 20, k 200 |
| step-position | free space | command steps ``step_m`` along z | m 20, b 20, k 200 |
| table-contact | surface ``gap_m`` below the tool | command to ``depth_m`` below it | b 500 |
| padded-contact | the same, a ``pad_thickness`` pad | the same | b 500 |
| adaptive-contact | the same, no pad | the same | b 500, adaptation |

Timeline: PI holds the start posture; the sensor is biased in free space
(50 readings from 0.4 s); at 1.0 s the switch controller changes PI ->
impedance (the arm held meanwhile); the event comes at ``t_event``. In
step-force the weight hangs from the start, so the sensor cannot be biased
without it: the emulated sensor has no offset, the bias stays zero, the
weight is sensed from the first cycle (-step_N along z), and the law runs
from the first cycle with the command at the model's equilibrium under the
weight (x_0 + step_N / k_z), so nothing moves until the release. See
docs/impedance.md for the metrics.

>>> sorted(SCENARIOS)[:2]
['adaptive-contact', 'padded-contact']
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controller.impedance.law import ImpedanceLaw
from controller.impedance.parameters import (
    PARAMETER_NAMES,
    ImpedanceParameters,
    parameters_with,
    parse_flag,
)
from experiments.impedance.environment import EnvironmentPlant
from experiments.impedance.force_loop import ForceLoop
from experiments.impedance.scenario_metrics import scenario_metrics
from station.in_process import InProcessRunner
from v15base.errors import UserError

__all__ = ["SCENARIOS", "SCENARIO_PARAMETERS", "ScenarioResult", "Q_START", "run_scenario",
           "simulate"]

# Start posture of the experiments: elbow bent so that a vertical tool motion
# needs little joint motion (dq/dz <= 0.7 rad/m; at the pick-and-place start
# joint 3 needs 2.7 rad/m and the 0.4 m/s of the step-force swing would
# saturate its servo driver).
Q_START = (0.7853, -0.7853, -1.0)
T_BIAS_S = 0.4
T_SWITCH_S = 1.0

# scenario (not law) parameters and their defaults; None: the plant's default
_COMMON = {"duration_s": 12.0, "t_event": 2.0, "noise_N": None, "seed": 0,
           "force_delay_cycles": 0}
_CONTACT = {"duration_s": 10.0, "gap_m": 0.05, "depth_m": 0.10, "surface_stiffness": None,
            "surface_damping": None, "pad_thickness": 0.0, "pad_stiffness": None,
            "pad_damping": None, "world_model_error_m": 0.0}
SCENARIOS = {
    "step-force": ({**_COMMON, "step_N": 25.0}, {"b": 20.0}),
    "step-position": ({**_COMMON, "step_m": -0.2}, {"b": 20.0}),
    "table-contact": ({**_COMMON, **_CONTACT}, {"b": 500.0}),
    "padded-contact": ({**_COMMON, **_CONTACT, "pad_thickness": 0.01}, {"b": 500.0}),
    "adaptive-contact": ({**_COMMON, **_CONTACT}, {"b": 500.0, "adaptation": True}),
}
_INTEGERS = ("seed", "force_delay_cycles")
SCENARIO_PARAMETERS = sorted({n for s, _ in SCENARIOS.values() for n in s})
_RANGES = {"duration_s": (0.5, 600.0), "t_event": (0.0, 600.0), "noise_N": (0.0, 100.0),
           "seed": (0, 2 ** 32 - 1), "force_delay_cycles": (0, 10), "step_N": (0.0, 500.0),
           "step_m": (-0.5, 0.5),
           "gap_m": (0.0, 0.5), "depth_m": (0.0, 0.5), "surface_stiffness": (0.0, 1e8),
           "surface_damping": (0.0, 1e6), "pad_thickness": (0.0, 0.1), "pad_stiffness": (0.0, 1e8),
           "pad_damping": (0.0, 1e6), "world_model_error_m": (-0.5, 0.5)}


@dataclass
class ScenarioResult:
    """One scenario run: per control cycle (t, s) the tool height of the
    measured joint angles, the model's (desired) height, the commanded
    height, the sensed vertical force and the damping used (NaN before the
    impedance law runs); the contact log at 1 ms (plant truth)."""

    name: str
    settings: dict
    parameters: ImpedanceParameters
    t: np.ndarray
    z: np.ndarray
    z_desired: np.ndarray
    z_command: np.ndarray
    force_z: np.ndarray
    b_z: np.ndarray
    servo_counts: np.ndarray
    contact_t: np.ndarray
    contact_force: np.ndarray
    t_event: float
    surface_height: float | None = None
    law_start: float = 0.0         # time of the first impedance cycle (s)
    messages: list = field(default_factory=list)
    faults: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)


def _split(name: str, params: dict) -> tuple[dict, dict]:
    if name not in SCENARIOS:
        raise UserError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    defaults, law_defaults = SCENARIOS[name]
    scenario, law = dict(defaults), dict(law_defaults)
    for key, value in params.items():
        if key in defaults:
            scenario[key] = value
        elif key in PARAMETER_NAMES:
            law[key] = value
        elif key in SCENARIO_PARAMETERS:
            raise UserError(f"parameter {key!r} does not apply to scenario {name!r}")
        else:
            raise UserError(f"unknown parameter {key!r}; scenario {name!r} takes "
                            f"{', '.join(sorted(defaults))} and the impedance law's "
                            f"{', '.join(PARAMETER_NAMES)}")
    for key, value in scenario.items():
        if value is None:
            continue
        lo, hi = _RANGES[key]
        try:
            v = int(value) if key in _INTEGERS else float(value)
        except (TypeError, ValueError):
            raise UserError(f"{key} = {value!r}: expected a number") from None
        if isinstance(value, bool) or not math.isfinite(v) or not lo <= v <= hi \
                or (key in _INTEGERS and float(value) != v):
            kind = "an integer" if key in _INTEGERS else "a number"
            raise UserError(f"{key} = {value!r}: must be {kind} in [{lo:g}, {hi:g}]")
        scenario[key] = v
    if scenario["t_event"] >= scenario["duration_s"]:
        raise UserError(f"t_event = {scenario['t_event']:g} s is not before the end of the run "
                        f"(duration_s = {scenario['duration_s']:g} s)")
    if name != "step-force" and scenario["t_event"] < T_SWITCH_S + 0.1:
        raise UserError(f"t_event = {scenario['t_event']:g} s: the switch to impedance happens "
                        f"at {T_SWITCH_S:g} s; the event must come at least 0.1 s later")
    return scenario, law


def simulate(name: str, params: dict | None = None, robot: str = "v15") -> ScenarioResult:
    """Run one scenario in lockstep; parameters as NAME: value (scenario
    parameters and the impedance law's, see the module text)."""
    s, law_settings = _split(name, dict(params or {}))
    q0 = np.asarray(Q_START, float)
    contact = "gap_m" in s
    world_model = parse_flag("world_model", law_settings.get("world_model", False))
    law = ImpedanceLaw(robot)
    x0 = law.arm.tip_position(q0)
    g = float(np.linalg.norm(law.robot.gravity))
    env: dict = {}
    surface = None
    if contact:
        surface = float(x0[2] - s["gap_m"])
        env.update(surface_enabled=True, surface_height=surface)
        for key in ("surface_stiffness", "surface_damping", "pad_stiffness", "pad_damping"):
            if s[key] is not None:
                env[key] = s[key]
        env["pad_thickness"] = s["pad_thickness"]
        if world_model and "surface_height" not in law_settings:
            law_settings["surface_height"] = surface + s["world_model_error_m"]
    if name == "step-force":
        if g <= 0.0:
            raise UserError(f"robot {robot!r} has no gravity: a hanging weight gives no force")
        env.update(hanging_mass=s["step_N"] / g, hanging_release_time=s["t_event"])
    p = parameters_with(ImpedanceParameters(), law_settings)
    law.set_parameters(p)

    faults = [] if s["noise_N"] is None else [{"kind": "force_noise", "sigma_N": s["noise_N"]}]
    plant = EnvironmentPlant(robot, q0, env)
    runner = None
    try:
        first_law = law if name == "step-force" else None
        runner = InProcessRunner(robot, q_start=q0, plant=plant, homing="skip", law=first_law,
                                 seed=int(s["seed"]), faults=faults)
        loop = ForceLoop(runner.client, robot=robot, delay=int(s["force_delay_cycles"]))
        loop.open()
        law.connect_force(loop.area)
        # one period with the servos still off (brakes on) so that the board
        # has converted frames when the first cycle reads it
        runner.stall(runner.cycle.period_ms)
        setpoint = _planner(name, s, law, x0, surface)
        rows: list = []
        seen = [0]

        def on_cycle(r, k: int) -> None:
            t = r.time_ms / 1000.0
            loop.tick(r.time_ms)
            if abs(t - T_BIAS_S) < 1e-9 and name != "step-force":
                loop.begin_bias()
            if abs(t - T_SWITCH_S) < 1e-9 and name != "step-force":
                r.cycle.request_switch(law)
            if k > 0:
                rows.append(_row(law, seen))

        rec = runner.run(setpoint, duration_s=s["duration_s"], on_cycle=on_cycle)
        rows.append(_row(law, seen))
    finally:
        if runner is not None:
            runner.close()
        plant_log = (plant.log.t.copy(), plant.log.force.copy())
        plant.close()
    rows_a = np.array(rows, dtype=float)
    started = np.nonzero(~np.isnan(rows_a[:, 0]))[0]
    z = np.array([law.arm.tip_position(q)[2] for q in rec.q_measured])
    result = ScenarioResult(
        name, s, p, rec.t, z, rows_a[:, 0], rows_a[:, 1], rows_a[:, 2], rows_a[:, 3],
        rec.servo_counts, plant_log[0], plant_log[1], s["t_event"], surface,
        float(rec.t[started[0]]) if len(started) else float("nan"),
        [m.text for m in rec.messages],
        [f"{f.t_ms} ms: {f.fault.label} ({f.detail})" for f in rec.fault_history])

    result.metrics = scenario_metrics(result)
    return result


def _row(law, seen: list) -> list[float]:
    """z_desired, z_command, force_z, b_z of the law's last cycle (NaN if it
    did not run in that cycle)."""
    if law.cycles == seen[0] or law.last is None:
        return [math.nan] * 4
    seen[0] = law.cycles
    s = law.last
    return [float(s.x_desired[2]), float(s.x_command[2]), float(s.force[2]), float(s.b[2])]


def _planner(name: str, s: dict, law, x0: np.ndarray, surface):
    """The path planner of the scenario: t -> joint setpoint or None (hold)."""
    if name == "step-force":
        # the model's equilibrium with the weight on: x_c = x_0 + F / k_z
        x_c = x0 + np.array([0.0, 0.0, s["step_N"] / float(law.parameters.k[2])])
        q_c = _ik(law, x_c, np.asarray(Q_START, float), "the equilibrium command")
        return lambda t: q_c
    after: list = []

    def setpoint(t: float):
        if t + 1e-9 < s["t_event"]:
            return None
        if not after:
            # from the command the law holds when the event comes (the switch's hold)
            x_c = law.last.x_command.copy()
            x_c[2] = x_c[2] + s["step_m"] if name == "step-position" else surface - s["depth_m"]
            after.append(_ik(law, x_c, law.last.q_desired, "the commanded position"))
        return after[0]

    return setpoint


def _ik(law, x: np.ndarray, q_guess, what: str) -> np.ndarray:
    q = law.ik.solve(x, q_guess)
    if law.ik.residual > 1e-6:
        raise UserError(f"{what} {np.round(x, 4).tolist()} m is out of the arm's reach "
                        f"(misses by {law.ik.residual:.3g} m)")
    return q


def run_scenario(name: str, params: dict | None = None, lockstep: bool = True,
                 robot: str = "v15") -> dict:
    """The scenario's metrics as a JSON-ready dict (the fields that apply:
    steady_deflection_m, natural_frequency_hz, damping_ratio,
    peak_contact_force_N, bounces, settling_s; None where a value could not
    be determined, e.g. a run that has not settled)."""
    if not lockstep:
        raise UserError("impedance scenarios run in lockstep only (lockstep=True); the "
                        "real-time runtime has no scenario driver")
    return dict(simulate(name, params, robot).metrics)
