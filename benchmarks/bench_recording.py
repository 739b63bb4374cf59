"""Recording speed: 60 s of a run's message mix written to the chunked MCAP
file (controller/recording/mcap_writer.py: JSON Schemas, chunks closed every
50 ms of virtual time with their message indexes, the frame transforms and
log entries derived) and read back (mcap_reader.py, CRC checked).

Per 10 ms of the run: a setpoint, a state, a plant truth and a motor sample
(24 000 messages; the writer adds 6 000 frame transforms). Baseline, measured
in the same run: the same messages through the mcap package's Writer with no
chunks, no schemas and nothing derived (the format's floor). Target: the
recorder keeps up with a lockstep run at the project's 10x real-time goal,
i.e. 60 s of messages written in well under 6 s.

    .venv/bin/python benchmarks/bench_recording.py [--runs 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import median_time, report  # noqa: E402

from station.recording.mcap_reader import read_recording  # noqa: E402
from station.recording.mcap_writer import RecordingWriter  # noqa: E402

RUN_S = 60


def messages() -> list[tuple[str, int, int, bytes]]:
    out = []
    for k in range(RUN_S * 100):
        t = 10 * k
        q = [0.7853 + 1e-3 * k % 0.2, -0.7853, -0.524]
        for topic, msg in (
            ("v15/cpu1/setpoint", {"t_ms": t, "q": q, "qd": [0.0, 0.0, 0.0], "planner": "sinewave"}),
            ("v15/cpu2/state", {"t_ms": t, "cycle": k + 1, "q": q, "setpoint": q, "fresh": True,
                                "servo_counts": [12, -40, 3], "servo_on": True, "faults": 0,
                                "mode": "running", "homed": [True] * 3, "stale": 0,
                                "planner_alive": True, "law": "pi"}),
            ("v15/hardware/plant", {"t_ms": t, "q": q, "qd": [0.01, 0.0, 0.0],
                                    "motor_speed": [1.0, 0.0, 0.0], "current": [0.5, 8.1, 0.2],
                                    "motor_torque": [0.1, 2.3, 0.05], "energy_J": 0.1 * k,
                                    "servo_powered": True, "brake_engaged": False,
                                    "overcurrent": False}),
            ("v15/cpu0/motor/data", {"t_ms": t, "current_A": [0.5, 8.1, 0.2],
                                     "motor_speed_rad_s": [1.0, 0.0, 0.0],
                                     "joint_velocity_rad_s": [0.01, 0.0, 0.0]}),
        ):
            msg["seq"] = k + 1
            out.append((topic, t, k + 1, json.dumps(msg, separators=(",", ":")).encode()))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    msgs = messages()
    tmp = Path(tempfile.mkdtemp(prefix="bench-recording-"))

    def ours():
        w = RecordingWriter(tmp / "ours.mcap", {"settings": {}}, overwrite=True)
        for m in msgs:
            w.write(*m)
        w.close({})

    def baseline():
        from mcap.writer import CompressionType, Writer

        with open(tmp / "plain.mcap", "wb") as fh:
            w = Writer(fh, use_chunking=False, compression=CompressionType.NONE)
            w.start()
            channels = {}
            for topic, t, seq, data in msgs:
                cid = channels.get(topic)
                if cid is None:
                    sid = w.register_schema(name=topic, encoding="jsonschema", data=b"{}")
                    cid = channels[topic] = w.register_channel(topic, "json", sid)
                w.add_message(cid, log_time=t * 1_000_000, publish_time=t * 1_000_000,
                              data=data, sequence=seq)
            w.finish()

    r_ours = median_time(ours, runs=args.runs)
    r_base = median_time(baseline, runs=args.runs)
    r_read = median_time(lambda: read_recording(tmp / "ours.mcap"), runs=args.runs)
    rec = read_recording(tmp / "ours.mcap")
    results = {
        "messages written (of the run)": len(msgs),
        "messages in the file (with derived)": len(rec.messages),
        "chunks": rec.chunks,
        "write, chunked with schemas and derived channels": r_ours,
        "write, baseline (unchunked, nothing derived)": r_base,
        "read back (CRC checked)": r_read,
        "ratio write ours / baseline": round(r_ours["median_s"] / r_base["median_s"], 2),
        "write, x real time (60 s of messages)": round(RUN_S / r_ours["median_s"], 1),
        "file size (bytes)": (tmp / "ours.mcap").stat().st_size,
        "target (60 s written in < 6 s)": "met" if r_ours["median_s"] < 6.0 else "missed",
    }
    report("recording: 60 s of a run's messages", results, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
