"""The hand controller server of CPU_0: the six-axis hand controller (x, y,
z, roll, pitch, yaw) on its RTI-600 channels (hil_interface.addresses
HAND_CONTROLLER). Requests OPEN, CLOSE, READ,
LOOPREAD; a reading is ``{"volts": [6], "axes": [6]}`` with axes = volts /
10 V (full deflection +-1).
"""

from __future__ import annotations

from controller.processes.cpu0.device import DeviceServer
from controller.processes.cpu0.rti600_server import channel_ops, read_channels
from hil_interface.addresses import HAND_CONTROLLER

__all__ = ["HandControllerServer"]

FULL_SCALE_V = 10.0


class HandControllerServer(DeviceServer):
    name = "hand"
    label = "hand controller"
    channels = list(HAND_CONTROLLER)

    def loop_transaction(self):
        return channel_ops(self.channels)

    def read(self, msg: dict) -> dict:
        to_volts = self.calibration.volts_of_code
        volts = [to_volts(c) for c in read_channels(self.client, self.channels)]
        return {"volts": [round(v, 6) for v in volts],
                "axes": [round(max(-1.0, min(1.0, v / FULL_SCALE_V)), 6) for v in volts]}
