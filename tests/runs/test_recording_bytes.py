"""The recording's bytes are those of the mcap package's writer and of the
plain JSON encoding of the frame transforms: the chunk writer
(mcap_chunks.py) against ``mcap.writer.Writer`` on random sequences of
records, the frame transforms encoder against ``frame_transforms`` (a dict
through the json module) on random joint angles, and a whole recording
against the same recording made with those two references."""

from __future__ import annotations

import io
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType, Writer

from station.recording import foxglove, mcap_writer
from station.recording.mcap_chunks import ChunkedWriter
from station.recording.mcap_reader import read_recording
from robot_model.parameters import load_robot

_U64 = st.integers(0, 2**63 - 1)
_TEXT = st.text(max_size=12)
_OPS = st.lists(st.one_of(
    st.tuples(st.just("schema"), _TEXT, st.sampled_from(["jsonschema", ""]), st.binary(max_size=40)),
    st.tuples(st.just("channel"), _TEXT, st.integers(0, 3)),
    st.tuples(st.just("message"), st.integers(0, 5), _U64, _U64, st.integers(0, 2**32 - 1),
              st.binary(max_size=300)),
    st.tuples(st.just("metadata"), _TEXT, st.dictionaries(_TEXT, _TEXT, max_size=3)),
    st.tuples(st.just("attachment"), _U64, _U64, _TEXT, _TEXT, st.binary(max_size=80)),
    st.tuples(st.just("flush")),
), max_size=120)


def _play(writer, ops) -> None:
    writer.start(profile="v15hil", library="v15hil-recorder")
    schemas = channels = 0
    for op in ops:
        kind = op[0]
        if kind == "schema":
            schemas = writer.register_schema(name=op[1], encoding=op[2], data=op[3])
        elif kind == "channel":
            channels = writer.register_channel(topic=op[1], message_encoding="json",
                                               schema_id=min(op[2], schemas))
        elif kind == "message" and channels:
            writer.add_message(1 + op[1] % channels, log_time=op[2], publish_time=op[3],
                               sequence=op[4], data=op[5])
        elif kind == "metadata":
            writer.add_metadata(op[1], op[2])
        elif kind == "attachment":
            writer.add_attachment(create_time=op[1], log_time=op[2], name=op[3],
                                  media_type=op[4], data=op[5])
        elif kind == "flush":
            writer.flush()
    writer.finish()


@settings(max_examples=150, deadline=None)
@given(ops=_OPS, chunk_size=st.sampled_from([0, 100, 700, 4096, 256 * 1024]))
def test_the_chunk_writer_writes_the_bytes_of_the_mcap_writer(ops, chunk_size):
    ours, theirs = io.BytesIO(), io.BytesIO()
    _play(ChunkedWriter(ours, chunk_size=chunk_size), ops)
    _play(Writer(theirs, chunk_size=chunk_size, compression=CompressionType.NONE), ops)
    assert ours.getvalue() == theirs.getvalue()


def _outcome(fn, *args):
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - the kind of failure is compared
        return type(exc)


_ANGLE = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                   st.sampled_from([0.0, -0.0, math.pi, -math.pi, 1e-300, 5e-324, 1e300]))


@pytest.mark.parametrize("robot", ["v15", "three-link"])
@settings(max_examples=300, deadline=None)
@given(q=st.lists(_ANGLE, min_size=3, max_size=4), ns=st.integers(0, 2**63 - 1))
def test_the_frame_transforms_encoder_writes_what_the_json_module_writes(robot, q, ns):
    arm = load_robot(robot)
    encoder = foxglove.FrameTransformsEncoder(arm)
    assert _outcome(encoder, q, ns) == _outcome(foxglove.frame_transforms, arm, q, ns)


def test_the_frame_transforms_encoder_refuses_what_frame_transforms_refuses():
    arm = load_robot("v15")
    encoder = foxglove.FrameTransformsEncoder(arm)
    for q in ([0.1, 0.2], None, {"a": 1}, ["x", 0.0, 0.0], [float("inf"), 0.0, 0.0]):
        assert _outcome(encoder, q, 0) == _outcome(foxglove.frame_transforms, arm, q, 0)
        assert isinstance(_outcome(encoder, q, 0), type)
    nan = json.loads(encoder([float("nan"), 0.0, 0.0], 10**9))
    assert math.isnan(nan["transforms"][0]["rotation"]["x"])


def _messages():
    """3 s of a run's mix: setpoint, state, plant, motor data every 10 ms,
    events now and then, plant messages without (usable) angles."""
    out = []
    for k in range(300):
        t = 10 * k
        q = [0.7853 + 0.3 * math.sin(0.01 * k), -0.7853 + 1e-3 * k, -0.524 - 1e-17 * k]
        for topic, msg in (
            ("v15/cpu1/setpoint", {"t_ms": t, "q": q, "qd": None, "planner": "sinewave"}),
            ("v15/cpu2/state", {"t_ms": t, "cycle": k + 1, "q": q, "mode": "running"}),
            ("v15/hardware/plant", {"t_ms": t, "q": q, "qd": [0.01, 0.0, -0.0],
                                    "energy_J": 0.1 * k, "servo_powered": True}),
            ("v15/cpu0/motor/data", {"t_ms": t, "current_A": [0.5, 8.1, 0.2]}),
        ):
            msg["seq"] = k + 1
            out.append((topic, t, k + 1, json.dumps(msg, separators=(",", ":")).encode(), msg))
        if k % 37 == 0:
            ev = {"t_ms": t, "process": "cpu2", "kind": "fault" if k % 2 else "message",
                  "text": f"event {k}", "seq": k // 37 + 1}
            out.append(("v15/cpu2/events", t, ev["seq"], json.dumps(ev).encode(), ev))
    out.append(("v15/hardware/plant", 3000, 301, b'{"t_ms":3000,"seq":301}',
                {"t_ms": 3000, "seq": 301}))
    for n, bad in enumerate(({"q": "abc"}, {"q": [0.1, 0.2]}, {"q": None})):
        msg = {"t_ms": 3000, **bad, "seq": 302 + n}
        out.append(("v15/hardware/plant", 3000, 302 + n, json.dumps(msg).encode(), msg))
    return out


def _record(path, decoded: bool) -> bytes:
    w = mcap_writer.RecordingWriter(path, {"settings": {"mode": "lockstep"}})
    for topic, t, seq, data, msg in _messages():
        w.write(topic, t, seq, data, msg if decoded else None)
    w.close({"cycles": 300})
    return path.read_bytes()


class _ReferenceTransforms:
    def __init__(self, robot) -> None:
        self.robot = robot

    def __call__(self, q, ns):
        return foxglove.frame_transforms(self.robot, q, ns)


def test_a_recording_is_the_one_the_mcap_writer_and_the_json_module_make(tmp_path, monkeypatch):
    fast = _record(tmp_path / "fast.mcap", decoded=False)
    fast_decoded = _record(tmp_path / "decoded.mcap", decoded=True)
    monkeypatch.setattr(mcap_writer, "ChunkedWriter", lambda stream, chunk_size: Writer(
        stream, chunk_size=chunk_size, compression=CompressionType.NONE))
    monkeypatch.setattr(foxglove, "FrameTransformsEncoder", _ReferenceTransforms)
    reference = _record(tmp_path / "reference.mcap", decoded=False)
    assert fast == reference
    assert fast_decoded == reference
    rec = read_recording(tmp_path / "fast.mcap")
    assert rec.complete and rec.chunks == 61
    assert len(rec.of("hardware/transforms")) == 300 and len(rec.of("log")) == 9
