"""Model-reference impedance control of CPU_2 (impedance.md): a controller
law that needs only the existing position controller.

Each cycle, from the setpoint (the planner's joint angles) and the measured
joint angles:

1. commanded tool position x_c = forward kinematics of the setpoint (and the
   cart velocity, see ``command_velocity``);
2. the sensed force: the newest sample of the force sensor's shared area
   (CPU_0's LOOPREAD data: calibrated, unbiased, at the selected tool, in
   sensor axes), turned into base axes with the tool frame's rotation at the
   measured posture (the sensor sits on link 3; robots.toml
   ``io.force_sensor_frame``);
3. damping adaptation (optional) picks b for this period;
4. one step of the mass-spring-damper model gives the desired tool position;
5. inverse kinematics (damped least squares from the last solution) turns it
   into joint setpoints, which :class:`controller.pi_law.PiLaw` - the one PI
   law - tracks: its counts are this law's output.

Only the three translational degrees of freedom are controlled (three
joints); orientation and the sensed torques are not used.

Switching: :meth:`ImpedanceLaw.reset` with a HoldState puts the model at rest
at the held posture's tool position and starts the PI loop bumpless from the
servo counts being output, so a switch between PI and impedance does not
jump. Parameters change at run time through
:meth:`ImpedanceLaw.set_parameters` (effective next cycle; the model's
position and velocity are kept).

>>> from controller.force_sensor import ForceArea
>>> from controller.law_protocol import HoldState
>>> area = ForceArea()
>>> law = ImpedanceLaw("v15", force=area)
>>> q0 = [0.7853, -0.7853, -0.524]
>>> law.reset(HoldState(q=q0, servo_counts=[0, 0, 0]))
>>> law.update(q0, q0).tolist()             # no force: the model rests at the command
[0, 0, 0]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from controller.calibration import calibration
from controller.impedance.adaptation import DampingAdaptation
from controller.impedance.inverse_kinematics import PositionIK
from controller.impedance.model import ImpedanceModel
from controller.impedance.parameters import ImpedanceParameters
from controller.law_protocol import HoldState
from controller.pi_law import PiLaw
from robot_model.parameters import load_robot
from robot_model.pinocchio_model import PinocchioArm
from v15base.errors import UserError

__all__ = ["ImpedanceLaw", "ImpedanceState"]


@dataclass(frozen=True)
class ImpedanceState:
    """What the law computed in its last cycle (base frame, SI)."""

    t: float                  # law time (s since reset)
    x_command: np.ndarray     # commanded tool position x_c
    x_desired: np.ndarray     # the model's position (the desired tool position)
    v_desired: np.ndarray
    x_measured: np.ndarray    # tool position of the measured joint angles
    force: np.ndarray         # sensed force, base axes
    b: np.ndarray             # damping used this cycle
    q_desired: np.ndarray     # joint setpoint handed to the PI loop
    ik_residual: float        # m, how far the joint setpoint misses x_desired
    fresh_force: bool         # a new force sample since the last cycle


class ImpedanceLaw:
    """Implements :class:`controller.law.ControllerLaw`.

    :param robot: robot of robots.toml (name or Robot).
    :param parameters: :class:`ImpedanceParameters` (default values if None).
    :param force: the force sensor's shared area (``latest()`` -> a sample
        with ``wrench`` or None); None: no sensor connected, zero force
        (see :meth:`connect_force`).
    :param device: the force sensor device (``open()`` / ``close()``, e.g.
        requests to CPU_0's server), opened and closed by the switch
        controller through :meth:`open` and :meth:`close`.
    """

    name = "impedance"
    # the command is the equilibrium of the target impedance, not a position
    # the drives track: CPU_2's step guard (controller.follow_limits) leaves it alone
    filters_setpoint = True
    devices = ("force",)      # CPU_0 devices the law reads (opened by the CPU_2 process)

    def __init__(self, robot="v15", parameters: ImpedanceParameters | None = None,
                 force=None, arm=None, device=None) -> None:
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.arm = arm or PinocchioArm(self.robot)
        self.ik = PositionIK.for_robot(self.robot, self.arm)
        self._sensor_in_tool = calibration(self.robot).force_sensor_frame == "tool"
        p = self.validate(parameters or ImpedanceParameters())
        self._p = p
        self.pi = PiLaw.for_robot(self.robot, p.pi)
        self.model = ImpedanceModel(p.m, p.b, p.k, p.integrator)
        self.adaptation = DampingAdaptation(p.adaptation) if p.adaptation else None
        self.force = force
        self.device = device
        self.stale_force = 0       # cycles without a new force sample
        self.cycles = 0            # updates since construction
        self.last: ImpedanceState | None = None
        self._started = False
        self._t = 0.0
        self._xc_prev = None
        self._q_desired = None
        self._last_sample = None

    # ---- collaborators ----

    def connect_force(self, area) -> None:
        """Hand in the force sensor's shared area (``latest()``)."""
        if area is not None and not callable(getattr(area, "latest", None)):
            raise UserError(f"force source {type(area).__name__} has no latest()")
        self.force = area

    # ---- ControllerLaw ----

    @property
    def period(self) -> float:
        return self._p.period

    @property
    def parameters(self) -> ImpedanceParameters:
        return self._p

    def validate(self, parameters: ImpedanceParameters) -> ImpedanceParameters:
        if not isinstance(parameters, ImpedanceParameters):
            raise UserError(f"impedance law parameters must be ImpedanceParameters, got "
                            f"{type(parameters).__name__}")
        return parameters.validated()

    def set_parameters(self, parameters: ImpedanceParameters) -> None:
        """New m, b, k, PI gains, adaptation; validated first (a UserError
        changes nothing), effective at the next update."""
        p = self.validate(parameters)
        self.pi.set_parameters(p.pi)
        self.model.set_parameters(p.m, p.b, p.k)
        self.model.integrator = p.integrator
        if p.adaptation is None:
            self.adaptation = None
        elif self.adaptation is None:
            self.adaptation = DampingAdaptation(p.adaptation)
        else:
            self.adaptation.set_parameters(p.adaptation)
        self._p = p

    def reset(self, state: HoldState | None = None) -> None:
        """Model at rest at the held posture's tool position; PI bumpless."""
        self.pi.reset(state)
        self._started = False
        self._t = 0.0
        self.stale_force = 0
        if self.adaptation is not None:
            self.adaptation.reset()
        if state is not None:
            self._start(np.asarray(state.q, float))

    def _start(self, q: np.ndarray) -> None:
        self.model.reset(self.arm.tip_position(q))
        self._xc_prev = None
        self._q_desired = q.copy()
        self._started = True

    def open(self) -> None:
        """Called by the switch controller before the law takes over: opens
        the force sensor device, if one was handed in."""
        if self.device is not None:
            self.device.open()

    def close(self) -> None:
        """Called by the switch controller when another law takes over."""
        if self.device is not None:
            self.device.close()

    # ---- the cycle ----

    def _sensed_force(self, q_measured) -> tuple[np.ndarray, bool]:
        """Force in base axes and whether the sample is new."""
        sample = None if self.force is None else self.force.latest()
        if sample is None:
            return np.zeros(3), False
        fresh = sample is not self._last_sample
        self._last_sample = sample
        f = np.asarray(sample.wrench[:3], float)
        if self._sensor_in_tool:
            # tip_position of q_measured was just computed: oMf holds its pose
            f = self.arm.data.oMf[self.arm.tool].rotation @ f
        return f, fresh

    def update(self, setpoint: Sequence[float], measured: Sequence[float]) -> np.ndarray:
        """One cycle (see the module text): int64 servo driver counts."""
        q_m = np.asarray(measured, float)
        if not self._started:
            self._start(q_m)
        dt = self._p.period
        x_c = self.arm.tip_position(np.asarray(setpoint, float))
        if self._p.command_velocity == "difference" and self._xc_prev is not None:
            v_c = (x_c - self._xc_prev) / dt
        else:
            v_c = np.zeros(3)
        self._xc_prev = x_c
        x_m = self.arm.tip_position(q_m)
        force, fresh = self._sensed_force(q_m)
        if not fresh:
            self.stale_force += 1
        b = None
        if self.adaptation is not None:
            b = self.adaptation.damping(self._t, float(np.linalg.norm(force)), float(x_m[2]))
        b_used = self.model.b.copy() if b is None else np.full(3, float(b))
        x_d = self.model.step(force, x_c, v_c, dt, b_used)
        q_d = self.ik.solve(x_d, self._q_desired)
        self._q_desired = q_d
        counts = self.pi.update(q_d, q_m)
        self.last = ImpedanceState(self._t, x_c, x_d, self.model.v.copy(), x_m, force, b_used,
                                   q_d.copy(), self.ik.residual, fresh)
        self._t += dt
        self.cycles += 1
        return counts

    @property
    def last_output(self) -> np.ndarray:
        return self.pi.last_output

    def report(self) -> dict | None:
        """The last cycle in plain numbers (base frame, m, N, kg/s) for the
        process's state message; None before the first cycle."""
        s = self.last
        if s is None:
            return None
        return {"x_command": s.x_command.round(6).tolist(),
                "x_desired": s.x_desired.round(6).tolist(),
                "x_measured": s.x_measured.round(6).tolist(),
                "force": s.force.round(4).tolist(), "b": s.b.round(3).tolist(),
                "fresh_force": bool(s.fresh_force), "ik_residual": round(float(s.ik_residual), 9)}
