"""The run's messages through their types (runtime/messages.py): what the
processes publish fits, a message that does not is refused with one line
naming the field - on a real Zenoh session the subscriber goes on, and a
refused counted message still counts (lockstep does not wait for it) - and
the run configuration is checked by the same library with its own lines."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from runtime.messages import (ControllerRequest, Done, Event, ForceSample, MessageRefused,
                              Plant, Register, Setpoint, Start, State, Stats, Tick, WorldRequest,
                              check, convert, parse)
from runtime.node import Node
from runtime.run_config import Ports, RunConfig
from runtime.zenoh_layout import CountedPublisher, encode
from v15base.errors import UserError

from .conftest import wait_until

STATE = {"t_ms": 120, "cycle": 12, "q": [0.7853, -0.7853, -0.524], "setpoint": [0.7853, -0.7853,
         -0.524], "fresh": True, "servo_counts": [0, 12, -3], "servo_on": True, "faults": 0,
         "mode": "running", "homed": [True, True, True], "stale": 0, "planner_alive": True,
         "law": "pi", "seq": 12}


def test_messages_as_published_fit_their_types():
    raw = encode(dict(STATE, law_state={"b": [1.0, 2.0, 3.0]}))
    s = parse(raw, State)
    assert s.q == STATE["q"] and s.law_state == {"b": [1.0, 2.0, 3.0]} and s.seq == 12
    sp = parse(encode({"t_ms": 10, "q": np.array([0.1, 0.2, 0.3]), "qd": None,
                       "planner": "file", "row": 2, "file_t": 0.01, "seq": 3}), Setpoint)
    assert (sp.t_ms, sp.q, sp.qd, sp.seq) == (10, [0.1, 0.2, 0.3], None, 3)   # row rides along
    tick = parse(b'{"t_ms":20,"due":{"cpu2":["cpu2.control"]},"seq":{"v15/cpu1/setpoint":2}}',
                 Tick)
    assert tick.due == {"cpu2": ["cpu2.control"]} and tick.lost == []
    reg = parse(encode({"op": "add", "process": "cpu1", "task": "cpu1.planner",
                        "period_ms": 10, "phase_ms": 0, "seq": {}}), Register)
    assert reg.period_ms == 10
    ev = parse(encode({"t_ms": 3, "process": "hardware", "kind": "power", "text": "servo power on",
                       "servo_powered": True, "seq": 1}), Event)
    assert ev.kind == "power"
    start = parse(encode({"started": True, "mode": "lockstep", "epoch_monotonic": 12.5,
                          "lead_s": 0.2, "host": "h"}), Start)
    assert start.epoch_monotonic == 12.5
    stats = {"process": "cpu2", "t_ms": 0, "mode": "lockstep", "cycles": 3,
             "tasks": {"cpu2.control": {"period_ms": 10, "cycles": 3, "missed": 0, "overruns": 0,
                                        "errors": 0, "busy_ms_mean": 0.1, "p50_ms": 0.0,
                                        "p99_ms": 0.0, "max_ms": 0.0}}}
    assert check(stats, Stats) is stats               # kept whole: the summary's counters
    assert parse(None, WorldRequest).command is None  # an empty request is {}


@pytest.mark.parametrize("raw, cls, line", [
    (b'{"t_ms":"20","process":"cpu2"}', Done, "done message refused: t_ms: expected `int`, got `str`"),
    (b'{"t_ms":true,"process":"cpu2"}', Done, "t_ms: expected `int`, got `bool`"),
    (b'{"t_ms":1,"q":[0.1,0.2]}', Setpoint, "setpoint message refused: q: expected `array` of length"),
    (b'{"t_ms":1,"q":[0.1,0.2,null]}', Setpoint, "q[2]: expected `float`, got `null`"),
    (b'{"t_ms":1}', Setpoint, "setpoint message refused: q: missing"),
    (b'{"t_ms":1,"due":{},"seq":{"k":"3"}}', Tick, "tick message refused: seq[...]: expected `int`"),
    (b'{"op":"move","process":"a","task":"b"}', Register, "op: invalid enum value 'move'"),
    (b'[1]', Done, "done message refused: expected `object`, got `array`"),
    (b'\xff', Done, "done message refused: payload is not JSON"),
])
def test_a_bad_message_is_refused_naming_the_field(raw, cls, line):
    with pytest.raises(MessageRefused, match=None) as exc:
        parse(raw, cls)
    assert line in str(exc.value) and "\n" not in str(exc.value)
    assert isinstance(exc.value, UserError)


def test_requests_through_their_types():
    r = convert({"command": "controller", "name": "impedance", "at_ms": 200}, ControllerRequest)
    assert (r.name, r.at_ms, r.bias, r.params) == ("impedance", 200, False, None)
    for bad, line in (({"command": "controller"}, "name: missing"),
                      ({"command": "controller", "name": "pi", "at_ms": -1}, "at_ms: expected `int` >= 0"),
                      ({"command": "controller", "name": "pi", "bias": 1}, "bias: expected `bool`")):
        with pytest.raises(MessageRefused, match=line):
            convert(bad, ControllerRequest)
    with pytest.raises(MessageRefused, match="wrench: expected `array` of length"):
        parse(encode({"t_ms": 1, "wrench": [0.0] * 5, "seq": 1}), ForceSample)


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_a_subscriber_refuses_a_bad_message_and_goes_on(mode):
    """On real sessions (real time) or the clock's relay (lockstep): the bad
    message reaches ``refused`` (one line naming the field), the good ones
    the callback; both count for lockstep."""
    cfg = RunConfig(ports=Ports.free(), mode=mode, duration_s=1.0)
    pub_node, sub_node = Node("cpu1", cfg), Node("cpu2", cfg)
    try:
        key = pub_node.layout.setpoint
        got, refused = [], []
        sub_node.subscribe(key, got.append, consumed=True, schema=Setpoint,
                           refused=lambda exc, seq: refused.append((str(exc), seq)))
        qs = ([0.1, 0.2, 0.3], [0.1, "x", 0.3], [0.4, 0.5, 0.6])
        if mode == "lockstep":
            # a relayed stream: no subscription of its own, the tick's inbox brings it
            assert sub_node.relayed_keys() == [key]
            sub_node.take_relayed([(key, encode({"t_ms": 10, "q": q, "seq": i + 1}))
                                   for i, q in enumerate(qs)])
            assert sub_node.tracker.received.get(key) == 3
        else:
            pub = CountedPublisher(pub_node.session, key, "realtime")
            sub_node.declare_ready()     # declared after the subscriber: seen after it
            assert not pub_node.wait_alive(["cpu2"], 20.0)
            for q in qs:
                pub.put({"t_ms": 10, "q": q})
            wait_until(lambda: sub_node.tracker.received.get(key) == 3, 10.0,
                       "3 setpoints counted")
        assert [m.q for m in got] == [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]
        assert refused == [("setpoint message refused: q[1]: expected `float`, got `str`", 2)]
    finally:
        for n in (pub_node, sub_node):
            n.stop()
            n.close()


def test_run_configuration_checked_by_the_schema():
    p = Ports.from_base(20000)
    cfg = RunConfig(ports=p, q_start=np.array([0.1, 0.2, 0.3]), external=["cpu1"])
    assert cfg.q_start == (0.1, 0.2, 0.3) and cfg.external == ("cpu1",)
    assert pickle.loads(pickle.dumps(cfg)) == cfg          # spawned children get it
    assert RunConfig(ports=p, duration_s=2).describe()["duration_s"] == 2     # as given
    for bad, line in (
            ({"mode": "fast"}, "time mode 'fast': expected one of realtime, lockstep"),
            ({"controller_period_ms": True}, "controller period ms = True: whole milliseconds"),
            ({"loop_period_ms": 10001}, "loop period ms = 10001: whole milliseconds in 1..10000"),
            ({"nice": 20}, "nice 20: an integer in -20..19"),
            ({"rt_priority": 100}, "real-time priority 100: an integer in 0..99"),
            ({"rt_priority": -2}, "real-time priority -2: an integer in 0..99"),
            ({"duration_s": 0}, "duration 0 s: must be positive"),
            ({"q_start": [0.0, 0.0]}, r"start posture: expected 3 joint angles, got \(0.0, 0.0\)"),
            ({"external": ("cpu1", "gpu")}, "--external 'gpu': expected cpu0, cpu1 or cpu2"),
            ({"homing": "later"}, "homing 'later': expected 'skip' or 'run'"),
            ({"supervised": "yes"}, "run configuration supervised: expected `bool`, got `str`")):
        with pytest.raises(UserError, match=line):
            RunConfig(ports=p, **bad)
    with pytest.raises(UserError, match="nice 99"):
        cfg.replace(nice=99)                               # a replaced one is checked too
