"""The motor state server of CPU_0: joint velocities and motor currents of
joints 1-3 from the RTI-600 channels the amplifiers' current monitors and
the divided tachometers are wired to (hil_interface.addresses).

current (A) = monitor volts * current_monitor_A_per_V; motor speed (rad/s) =
tachometer volts / tach_V_per_rad_s (the software's calibration,
controller/calibration.toml); joint velocity = transmission matrix @ motor
speed. Requests OPEN, CLOSE, READ, LOOPREAD; a reading is
``{"current_A", "motor_speed_rad_s", "joint_velocity_rad_s"}``.
"""

from __future__ import annotations

import numpy as np

from controller.processes.cpu0.device import DeviceServer
from controller.processes.cpu0.rti600_server import channel_ops, read_channels
from hil_interface.addresses import CURRENT_MONITOR, TACHOMETER
from robot_model.parameters import load_robot

__all__ = ["MotorStateServer"]


class MotorStateServer(DeviceServer):
    name = "motor"
    label = "motor state"
    channels = list(CURRENT_MONITOR) + list(TACHOMETER)

    def __init__(self, node, client, loop_period_ms: int = 10) -> None:
        super().__init__(node, client, loop_period_ms)
        self.T = np.asarray(load_robot(node.config.robot).drives.motor_to_joint, float)

    def loop_transaction(self):
        return channel_ops(self.channels)

    def read(self, msg: dict) -> dict:
        cal = self.calibration
        volts = [cal.volts_of_code(c) for c in read_channels(self.client, self.channels)]
        current = np.array(volts[:3]) * cal.current_monitor_A_per_V
        speed = np.array(volts[3:]) / cal.tach_V_per_rad_s
        return {"current_A": current.round(6), "motor_speed_rad_s": speed.round(6),
                "joint_velocity_rad_s": (self.T @ speed).round(8)}
