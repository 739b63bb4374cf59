"""The CPU_1 process: the path planner task (one setpoint per planner
period, time stamped, on ``cpu1/setpoint``), the switch path planner task,
the user task (``cpu1/user``) and the upload task (``cpu1/upload``).

The planner period is ``--planner-period-ms`` at the start (a setpoint file
brings its own) and can be changed by the user task; the setpoints carry the
planner's name and, for the file planner, the data row.
"""

from __future__ import annotations

import numpy as np

from controller.processes.cpu1.file_planner import FilePlanner
from controller.processes.cpu1.hand_controller import HandControllerPlanner, warm_up
from controller.processes.cpu1.hold import HoldPlanner
from controller.processes.cpu1.path_planner import PlannerLimits
from controller.processes.cpu1.sinewave import SinewavePlanner
from controller.processes.cpu1.switch_planner import SwitchPathPlanner
from controller.processes.cpu1.upload import UploadArea
from controller.processes.cpu1.user_task import UserTask
from controller.processes.devices import DeviceControl
from runtime.messages import HandSample, State
from runtime.node import Node
from runtime.pacing import Task
from runtime.run_config import PLANNERS, RunConfig
from v15base.errors import UserError

__all__ = ["Cpu1Process", "check_planner", "main", "make_planner"]

TASK = "cpu1.planner"
# CPU_2's modes in which it holds the arm where it stands, whatever CPU_1 sends
HELD_MODES = ("homing", "fault", "servo_off")


class Cpu1Process:
    def __init__(self, node: Node) -> None:
        self.node = node
        cfg = self.config = node.config
        lay = node.layout
        self.limits = PlannerLimits(cfg.robot, cfg.planner_period_ms, cfg.controller_period_ms)
        self.hold = HoldPlanner(self.limits, cfg.q_start)
        if not cfg.lockstep:       # lockstep: virtual time waits for a switch's imports
            warm_up()
        self.hand_axes = None
        self.upload = UploadArea()
        self.devices = DeviceControl(node.session, lay, cfg.planner_period_ms)
        initial = self.make_planner(cfg.planner, cfg.planner_params, cfg.setpoints)
        if initial.devices:
            missing = node.wait_alive(["cpu0"], 60.0)
            if missing:
                raise UserError("cpu0 did not come up: the planner's devices cannot open")
            for d in initial.devices:
                self.devices.open(d)
        self.switcher = SwitchPathPlanner(self.hold, initial, self.devices, node.event,
                                          synchronous=cfg.lockstep)
        self.user = UserTask(self.switcher, self.make_planner, cfg.planner_period_ms,
                             set_period=self.set_period)
        self._followed = False     # CPU_2 has followed the planner (not holding)
        self._state_ms = None      # the time of the last state received
        self.setpoint_pub = node.counted(lay.setpoint, "realtime")
        # the state is kept whole (the upload area's records): checked, as a dict
        node.subscribe(lay.state, self.on_state, consumed=True, schema=State, raw=True,
                       with_payload=True)
        node.subscribe(lay.device_data("hand"), self.on_hand, consumed=True, schema=HandSample)
        node.queryable(lay.user, self.user.handle)
        node.queryable(lay.upload, self.upload.handle)
        node.on_control("status", lambda msg: self.user.status())
        node.add_stats(lambda: {"planner": self.switcher.active.name,
                                "setpoints_sent": self.setpoint_pub.count})
        node.add_task(Task(TASK, cfg.planner_period_ms, self.tick))

    def set_period(self, period_ms: int) -> None:
        """Change the planner task's period (its step limit with it)."""
        self.limits.set_period(period_ms)
        self.node.set_task_period(TASK, period_ms)
        self.node.event("period", f"planner period {period_ms} ms", period_ms=period_ms)

    def make_planner(self, name, params=None, setpoints=None):
        """A new planner by name (validated: UserError names what is wrong)."""
        return make_planner(name, self.limits, self.config.q_start, self.config.robot, params,
                            setpoints, lambda: self.hand_axes)

    def on_state(self, msg: dict, payload: bytes) -> None:
        self.upload.add("state", msg, payload)         # as received: not encoded again
        self._state_ms = msg.get("t_ms")
        if not msg.get("holding"):
            self._followed = True
        elif self._followed or msg.get("mode") in HELD_MODES:
            # the controller holds the arm (homing, a fault, servo off, a
            # controller switch, a program stop): hold tracks where it stands
            # (its measured angles, in the homed coordinates once homing
            # zeroed a joint); a planner it had followed is stopped
            self.switcher.controller_holds(
                msg["q"], f"mode {msg.get('mode')}, servo "
                f"{'on' if msg.get('servo_on') else 'off'}", stop_planner=self._followed)

    def on_hand(self, msg: HandSample) -> None:
        self.hand_axes = msg.axes

    def tick(self, _t_nominal: int) -> None:
        sp = self.switcher.step(self.node.time.now_ms())
        msg = {"t_ms": self.node.time.now_ms(), "q": sp.q,
               "qd": None if sp.qd is None else np.asarray(sp.qd, float),
               "state_ms": self._state_ms}
        msg.update(sp.info)
        payload = self.setpoint_pub.put(msg)
        self.upload.add("setpoints", msg, payload)      # as published: not encoded again


def make_planner(name, limits: PlannerLimits, q_start, robot: str = "v15", params=None,
                 setpoints=None, hand_source=lambda: None):
    """A path planner by name, its parameters checked (UserError names what
    is wrong): ``hold`` (params: q), ``sinewave`` (centre, amplitude,
    frequency, phase), ``file`` (a setpoint file), ``hand`` (gain_m_s,
    deadband, damping; reads ``hand_source()``)."""
    params = dict(params or {})
    if name == "hold":
        p = HoldPlanner(limits, params.pop("q", q_start))
        p.set(params)
        return p
    if name == "sinewave":
        return SinewavePlanner(limits, params)
    if name == "file":
        if not setpoints:
            raise UserError("the file planner needs a setpoint file")
        p = FilePlanner(limits, setpoints, robot)
        p.set(params)
        return p
    if name == "hand":
        return HandControllerPlanner(limits, hand_source, params)
    raise UserError(f"unknown planner {name!r}; known: {', '.join(PLANNERS)}")


def check_planner(config: RunConfig) -> None:
    """Build the run's first planner and start it from the start posture, as
    CPU_1 will: bad parameters are refused before any process starts."""
    limits = PlannerLimits(config.robot, config.planner_period_ms, config.controller_period_ms)
    p = make_planner(config.planner, limits, config.q_start, config.robot, config.planner_params,
                     config.setpoints)
    p.start(0, np.asarray(config.q_start, float))


def main(config: RunConfig) -> int:
    """The CPU_1 process of a run."""
    node = Node("cpu1", config)
    try:
        Cpu1Process(node)
    except Exception:
        node.close()
        raise
    return node.serve()
