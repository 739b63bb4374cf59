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

The fields of :class:`RunConfig` are typed and constrained in their
annotations (``Annotated[int, Meta(ge=1, le=10000)]``, ``Literal`` choices),
and checked by msgspec, the schema library of the run's messages
(:mod:`runtime.messages`), whenever a configuration is made or replaced; a
refusal is one line naming the field (:data:`REFUSALS`).
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta

from hil_interface.zenoh_config import free_port, loopback_endpoint
from robot_model.parameters import load_robot
from runtime.messages import field_of
from runtime.pacing import DEFAULT_RT_PRIORITY, fifo_permitted
from runtime.run_names import MODES, PLANNERS
from v15base.errors import UserError

__all__ = ["MODES", "PLANNERS", "Ports", "RunConfig"]

SESSIONS = ("supervisor", "hardware", "cpu0", "cpu1", "cpu2")

MAX_DURATION_S = 366 * 24 * 3600.0
Millis = Annotated[int, Meta(ge=1, le=10000)]      # a period: whole milliseconds in 1..10000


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
    mode: Literal["realtime", "lockstep"] = "realtime"
    prefix: str = "v15"
    robot: str = "v15"
    q_start: tuple[float, float, float] | None = None
    seed: Any = 0
    # at most a year of virtual or real time: the clocks count whole milliseconds
    duration_s: Annotated[float, Meta(gt=0, le=MAX_DURATION_S)] | None = None
    controller: str = "pi"
    controller_params: dict = field(default_factory=dict)  # NAME: value of the law (--param)
    controller_period_ms: Millis = 10
    controller_phase_ms: int | None = None
    homing: Literal["skip", "run"] = "skip"
    planner: Literal["hold", "sinewave", "file", "hand"] = "hold"
    planner_params: dict = field(default_factory=dict)
    setpoints: Any = None
    planner_period_ms: Millis = 10
    plant_publish_ms: Millis = 10
    loopread: tuple[str, ...] = ("motor",)
    loop_period_ms: Millis = 10
    can_timeout_ms: float | None = None
    faults: list = field(default_factory=list)
    plant_overrides: dict = field(default_factory=dict)   # FMU parameters of a "truth" plant
    setpoint_delay: dict = field(default_factory=dict)    # injected delay on the setpoint path (cpu2)
    expect: tuple[str, ...] = ("cpu0", "cpu1", "cpu2")
    # processes an outside program plays (v15 run --external)
    external: tuple[Literal["cpu0", "cpu1", "cpu2"], ...] = ()
    supervised: bool = False
    # the file of the run's Zenoh credentials (a path: the password is only in the file,
    # mode 0600; docs/zenoh_layout.md, Trust boundary); None: v15 run makes one per run
    credentials: str | None = None
    stats_interval_s: float = 1.0
    start_lead_s: float = 0.2
    task_timeout_s: float = 30.0
    process_image: bool = True     # lockstep: the per-cycle process image (docs/runtime.md)
    nice: Annotated[int, Meta(ge=-20, le=19)] = 0
    # real time: SCHED_FIFO priority 1..99 of every process (0: off; -1, the
    # default: DEFAULT_RT_PRIORITY where the machine permits it, else 0)
    rt_priority: Annotated[int, Meta(ge=-1, le=99)] = -1

    def __post_init__(self) -> None:
        q = self.q_start
        if q is None:
            q = load_robot(self.robot).postures["pick_place_start"]
        if hasattr(q, "tolist"):       # a numpy array of angles
            q = q.tolist()
        if isinstance(q, (list, tuple)):
            q = [x.item() if hasattr(x, "item") else x for x in q]
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        values["q_start"] = q
        try:
            checked = msgspec.convert(values, _schema())
        except msgspec.ValidationError as exc:
            raise UserError(_refusal(exc, values)) from None
        # the checked values of the sequences (angles as floats, lists as tuples)
        self.q_start = checked.q_start
        self.loopread = checked.loopread
        self.expect = checked.expect
        self.external = checked.external
        if self.rt_priority == -1:
            self.rt_priority = DEFAULT_RT_PRIORITY if not self.lockstep and fifo_permitted() else 0
        if self.planner == "file" and not self.setpoints:
            raise UserError("the file planner needs a setpoint file (--setpoints FILE)")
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
        the same settings describe themselves alike; nor the process image,
        which changes how the register accesses travel, never what they do:
        a run with it and without it records the same bytes; nor where the
        credentials are)."""
        d = dataclasses.asdict(self)
        for k in ("ports", "supervised", "stats_interval_s", "start_lead_s", "task_timeout_s",
                  "expect", "process_image", "credentials"):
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


REFUSALS = {
    # field: the one line of a refused value (v: the value)
    "mode": lambda v: f"time mode {v!r}: expected one of {', '.join(MODES)}",
    "planner": lambda v: f"planner {v!r}: expected one of {', '.join(PLANNERS)}",
    "homing": lambda v: f"homing {v!r}: expected 'skip' or 'run'",
    "nice": lambda v: f"nice {v!r}: an integer in -20..19",
    "rt_priority": lambda v: f"real-time priority {v!r}: an integer in 0..99 "
                             "(0: the normal scheduler; -1: SCHED_FIFO where permitted)",
    "controller_params": lambda v: f"controller parameters {v!r}: expected NAME: value pairs",
    "duration_s": lambda v: f"duration {v!r} s: must be positive and at most {MAX_DURATION_S:g} s",
    "q_start": lambda v: f"start posture: expected 3 joint angles, got {v!r}",
    **{name: (lambda v, name=name: f"{name.replace('_', ' ')} = {v!r}: whole milliseconds "
                                   "in 1..10000")
       for name in ("controller_period_ms", "planner_period_ms", "plant_publish_ms",
                    "loop_period_ms")},
}

_SCHEMA: list = []


def _schema() -> type:
    """The checking type of RunConfig's fields: a msgspec Struct made from
    the dataclass's own annotations (one source of truth)."""
    if not _SCHEMA:
        hints = typing.get_type_hints(RunConfig, include_extras=True)
        _SCHEMA.append(msgspec.defstruct(
            "RunConfigFields", [(f.name, hints[f.name]) for f in dataclasses.fields(RunConfig)],
            forbid_unknown_fields=True))
    return _SCHEMA[0]


def _refusal(exc: msgspec.ValidationError, values: dict) -> str:
    """The one line of a refused run configuration, naming the field."""
    path, reason = field_of(exc)
    name = path.split("[", 1)[0].split(".", 1)[0]
    value = values.get(name)
    if name == "external" and "[" in path:
        index = int(path.split("[", 1)[1].split("]", 1)[0])
        return f"--external {value[index]!r}: expected cpu0, cpu1 or cpu2"
    if name == "q_start":
        value = tuple(value) if isinstance(value, list) else value
    text = REFUSALS.get(name)
    if text is not None:
        return text(value)
    return f"run configuration {path}: {reason}"
