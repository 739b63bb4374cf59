"""The CPU_0 process: the device servers (RTI-600, motor state, hand
controller, force sensor), each a queryable ``cpu0/<device>`` with its
LOOPREAD data on ``cpu0/<device>/data``, and the data dump ``cpu0/dump``.
All reach the hardware through one register client over the Zenoh CAN bus
the hardware process serves to CPU_0.

The devices named in ``loopread`` (config) are opened and looped from the
start (``v15 run`` loops the motor state, so measured currents and speeds are
recorded).
"""

from __future__ import annotations

from controller.processes.cpu0.data_dump import DataDump
from controller.processes.cpu0.device import LockedClient
from controller.processes.cpu0.force_sensor_server import ForceSensorServer
from controller.processes.cpu0.hand_controller_server import HandControllerServer
from controller.processes.cpu0.motor_state_server import MotorStateServer
from controller.processes.cpu0.rti600_server import Rti600Server
from hil_interface.client import READY_PROBE_TIMEOUT_S, RegisterClient
from hil_interface.process_image import ProcessImage
from hil_interface.transports.can_bus import CanTransport
from hil_interface.transports.zenoh_can import ZenohCanBus
from runtime import startup
from runtime.messages import Reply, convert
from runtime.node import Node
from runtime.run_config import RunConfig
from v15base.errors import UserError

__all__ = ["Cpu0Process", "main"]

SERVERS = (Rti600Server, MotorStateServer, HandControllerServer, ForceSensorServer)


class Cpu0Process:
    def __init__(self, node: Node) -> None:
        self.node = node
        cfg = node.config
        lay = node.layout
        bus = ZenohCanBus(channel=lay.can_channel("cpu0"), connect=[cfg.ports.can("cpu0")],
                          connect_wait_ms=0)   # it probes until the emulator answers
        transport = CanTransport(bus, timeout_s=cfg.can_timeout_s, own_bus=True)
        if cfg.lockstep and cfg.process_image:
            # the loops' readings travel with the ticks (hil_interface.process_image)
            transport = node.image = ProcessImage(transport)
        client = RegisterClient(transport)
        try:
            client.wait_ready(timeout_s=60.0, probe_timeout_s=READY_PROBE_TIMEOUT_S)
            startup.mark("emulator")
        except Exception:
            client.close()
            raise
        self.client = LockedClient(client)
        node.at_close(self.client.close)
        self.devices = {cls.name: cls(node, self.client, cfg.loop_period_ms) for cls in SERVERS}
        for name, dev in self.devices.items():
            node.queryable(lay.device(name), dev.handle)
        self.dump = DataDump(self.devices)
        node.queryable(lay.dump, self.dump.handle)
        node.add_stats(lambda: {"devices": {n: {"open": d.is_open, "looping": d.looping,
                                                "samples": d.samples}
                                            for n, d in self.devices.items()}})
        for name in cfg.loopread:
            if name not in self.devices:
                raise UserError(f"loopread device {name!r}: expected one of "
                                f"{', '.join(self.devices)}")
            dev = self.devices[name]
            r = convert(dev.handle({"request": "OPEN"}), Reply)
            if not r.ok:
                raise UserError(f"cpu0 {name}: OPEN failed: {r.error}")
            dev.start_loop(cfg.loop_period_ms)


def main(config: RunConfig) -> int:
    """The CPU_0 process of a run."""
    node = Node("cpu0", config)
    try:
        Cpu0Process(node)
    except Exception:
        node.close()
        raise
    return node.serve()
