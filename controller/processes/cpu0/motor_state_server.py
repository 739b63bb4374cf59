"""The motor state server of CPU_0: joint velocities and motor currents of
joints 1-3 from the RTI-600 channels the amplifiers' current monitors and
the divided tachometers are wired to (robots.toml ``[robots.v15.io]``).

current (A) = monitor volts * current_monitor_A_per_V; motor speed (rad/s) =
tachometer volts / tach_V_per_rad_s; joint velocity = transmission matrix @
motor speed. Requests OPEN, CLOSE, READ, LOOPREAD; a reading is
``{"current_A", "motor_speed_rad_s", "joint_velocity_rad_s"}``.
"""

from __future__ import annotations

import numpy as np

from controller.processes.cpu0.device import DeviceServer
from controller.processes.cpu0.rti600_server import code_volts, read_channels

__all__ = ["MotorStateServer"]


class MotorStateServer(DeviceServer):
    name = "motor"
    label = "motor state"

    def __init__(self, node, client, loop_period_ms: int = 10) -> None:
        from io_emulator.io_parameters import load_io
        from robot_model.parameters import load_robot

        super().__init__(node, client, loop_period_ms)
        robot = node.config.robot
        self.io = load_io(robot)
        self.T = np.asarray(load_robot(robot).drives.motor_to_joint, float)
        self.channels = list(self.io.rti600_current_monitor) + list(self.io.rti600_tachometer)

    def read(self, msg: dict) -> dict:
        volts = [code_volts(c) for c in read_channels(self.client, self.channels)]
        current = np.array(volts[:3]) * self.io.current_monitor_A_per_V
        speed = np.array(volts[3:]) / self.io.tach_V_per_rad_s
        return {"current_A": current.round(6), "motor_speed_rad_s": speed.round(6),
                "joint_velocity_rad_s": (self.T @ speed).round(8)}
