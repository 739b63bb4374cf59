"""The configuration of one run, handed to every process (picklable: the
supervisor passes it to spawned children; ``v15 process`` builds it from
flags).

Ports: every process's main Zenoh session listens on its own loopback port and
connects to the ports of all the others (a full mesh of peers: Zenoh peers do
not route for each other), the supervisor included. The two CAN buses (the
hardware process serves one per client CPU) have their own sessions and ports.
``Ports.from_base(N)`` gives the fixed layout N, N+1, ... N+6 for processes
started by hand; ``Ports.free()`` picks free ports for one run.

>>> p = Ports.from_base(7447)
>>> p.hardware, p.can_cpu2
(7448, 7453)
>>> p.session("cpu1")[0]
['tcp/127.0.0.1:7450']
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from hil_interface.zenoh_config import free_port, loopback_endpoint
from v15base.errors import UserError

__all__ = ["MODES", "PLANNERS", "Ports", "RunConfig"]

MODES = ("realtime", "lockstep")
PLANNERS = ("hold", "sinewave", "file", "hand")
SESSIONS = ("supervisor", "hardware", "cpu0", "cpu1", "cpu2")


@dataclass(frozen=True)
class Ports:
    """Loopback TCP ports of a run."""

    supervisor: int
    hardware: int
    cpu0: int
    cpu1: int
    cpu2: int
    can_cpu0: int
    can_cpu2: int

    @classmethod
    def from_base(cls, base: int) -> "Ports":
        if not 1024 <= int(base) <= 65535 - 6:
            raise UserError(f"base port {base}: must be in 1024..65529")
        b = int(base)
        return cls(b, b + 1, b + 2, b + 3, b + 4, b + 5, b + 6)

    @classmethod
    def free(cls) -> "Ports":
        ports: set[int] = set()
        while len(ports) < 7:
            ports.add(free_port())
        return cls(*sorted(ports))

    def session(self, name: str) -> tuple[list[str], list[str]]:
        """(listen, connect) endpoints of process ``name``'s main session."""
        if name not in SESSIONS:
            raise UserError(f"unknown process {name!r}; known: {', '.join(SESSIONS)}")
        own = getattr(self, name)
        others = [loopback_endpoint(getattr(self, n)) for n in SESSIONS if n != name]
        return [loopback_endpoint(own)], others

    def can(self, cpu: str) -> str:
        """Endpoint of the CAN bus the hardware serves to ``cpu``."""
        return loopback_endpoint(getattr(self, f"can_{cpu}"))


@dataclass
class RunConfig:
    """Everything the four processes of a run agree on.

    Times are whole milliseconds; ``duration_s`` None runs until stopped.
    ``controller_phase_ms`` None: half a controller period in real time (the
    controller runs between two planner ticks, so each cycle finds exactly one
    new setpoint), 0 in lockstep (a setpoint sent in tick t is taken by the
    cycle of the next controller tick).
    """

    ports: Ports
    mode: str = "realtime"
    prefix: str = "v15"
    robot: str = "v15"
    q_start: tuple[float, float, float] | None = None
    seed: int = 0
    duration_s: float | None = None
    controller: str = "pi"
    controller_params: dict = field(default_factory=dict)  # NAME: value of the law (--param)
    controller_period_ms: int = 10
    controller_phase_ms: int | None = None
    homing: str = "skip"
    planner: str = "hold"
    planner_params: dict = field(default_factory=dict)
    setpoints: str | None = None
    planner_period_ms: int = 10
    plant_publish_ms: int = 10
    loopread: tuple[str, ...] = ("motor",)
    loop_period_ms: int = 10
    can_timeout_ms: float | None = None
    faults: list = field(default_factory=list)
    plant_overrides: dict = field(default_factory=dict)   # FMU parameters of a "truth" plant
    setpoint_delay: dict = field(default_factory=dict)    # injected delay on the setpoint path (cpu2)
    expect: tuple[str, ...] = ("cpu0", "cpu1", "cpu2")
    external: tuple[str, ...] = ()   # processes an outside program plays (v15 run --external)
    supervised: bool = False
    stats_interval_s: float = 1.0
    start_lead_s: float = 0.2
    task_timeout_s: float = 30.0
    nice: int = 0
    rt_priority: int = 0        # real time: SCHED_FIFO priority 1..99 of every process (0: off)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise UserError(f"time mode {self.mode!r}: expected one of {', '.join(MODES)}")
        if self.planner not in PLANNERS:
            raise UserError(f"planner {self.planner!r}: expected one of {', '.join(PLANNERS)}")
        if self.homing not in ("skip", "run"):
            raise UserError(f"homing {self.homing!r}: expected 'skip' or 'run'")
        if isinstance(self.nice, bool) or not isinstance(self.nice, int) or not -20 <= self.nice <= 19:
            raise UserError(f"nice {self.nice!r}: an integer in -20..19")
        if isinstance(self.rt_priority, bool) or not isinstance(self.rt_priority, int) \
                or not 0 <= self.rt_priority <= 99:
            raise UserError(f"real-time priority {self.rt_priority!r}: an integer in 0..99 "
                            "(0: the normal scheduler)")
        for name in ("controller_period_ms", "planner_period_ms", "plant_publish_ms",
                     "loop_period_ms"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 10000:
                raise UserError(f"{name.replace('_', ' ')} = {v!r}: whole milliseconds in 1..10000")
        if not isinstance(self.controller_params, dict):
            raise UserError(f"controller parameters {self.controller_params!r}: expected "
                            "NAME: value pairs")
        if self.duration_s is not None and not (self.duration_s > 0):
            raise UserError(f"duration {self.duration_s!r} s: must be positive")
        if self.planner == "file" and not self.setpoints:
            raise UserError("the file planner needs a setpoint file (--setpoints FILE)")
        if self.q_start is None:
            from robot_model.parameters import load_robot

            self.q_start = tuple(float(x) for x in load_robot(self.robot).postures["pick_place_start"])
        if len(self.q_start) != 3:
            raise UserError(f"start posture: expected 3 joint angles, got {self.q_start!r}")
        self.q_start = tuple(float(x) for x in self.q_start)
        self.loopread = tuple(self.loopread)
        self.expect = tuple(self.expect)
        self.external = tuple(self.external)
        for name in self.external:
            if name not in ("cpu0", "cpu1", "cpu2"):
                raise UserError(f"--external {name!r}: expected cpu0, cpu1 or cpu2")
        if self.external and self.lockstep:
            raise UserError("--external needs --realtime: an outside program does not follow "
                            "the lockstep clock")

    @property
    def lockstep(self) -> bool:
        return self.mode == "lockstep"

    @property
    def controller_phase(self) -> int:
        if self.controller_phase_ms is not None:
            return int(self.controller_phase_ms)
        return 0 if self.lockstep else self.controller_period_ms // 2

    @property
    def can_timeout_s(self) -> float:
        """How long a register exchange waits: generous in lockstep (virtual
        time stands still meanwhile), bounded in real time."""
        if self.can_timeout_ms is not None:
            return float(self.can_timeout_ms) / 1000.0
        return 5.0 if self.lockstep else 0.05

    @property
    def duration_ms(self) -> int | None:
        return None if self.duration_s is None else int(round(self.duration_s * 1000))

    def replace(self, **changes) -> "RunConfig":
        return dataclasses.replace(self, **changes)

    def describe(self) -> dict:
        """The settings that define the run's behaviour (no ports: two runs of
        the same settings describe themselves alike)."""
        d = dataclasses.asdict(self)
        for k in ("ports", "supervised", "stats_interval_s", "start_lead_s", "task_timeout_s",
                  "expect"):
            d.pop(k, None)
        d["controller_phase_ms"] = self.controller_phase
        d["can_timeout_ms"] = self.can_timeout_s * 1000.0
        d["loopread"] = list(self.loopread)
        d["q_start"] = list(self.q_start)
        if not self.external:
            d.pop("external", None)
        else:
            d["external"] = list(self.external)
        return d
