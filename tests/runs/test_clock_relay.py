"""Lockstep, the clock as the hub (docs/runtime.md): the periodic streams
reach the run's processes and its recorder with the clock's messages, and
are still published on their own keys, with the same bytes, for any other
subscriber - a Zenoh program of the user's, a Foxglove bridge."""

from __future__ import annotations

import json
import threading

from station.recording.mcap_reader import read_recording

SINE = {"amplitude": [0.1, 0.05, 0.05], "frequency": [0.5, 0.5, 0.5]}


def test_an_outside_subscriber_sees_the_relayed_streams_on_their_keys(config, start_run,
                                                                      tmp_path):
    cfg = config(mode="lockstep", duration_s=3.0, planner="sinewave", planner_params=SINE)
    run = start_run(cfg, "relay")
    lay = run.layout
    seen: dict[str, list[bytes]] = {lay.state: [], lay.plant: [], lay.setpoint: [],
                                    lay.device_data("motor"): []}
    lock = threading.Lock()

    def on_sample(sample) -> None:
        with lock:
            seen[str(sample.key_expr)].append(sample.payload.to_bytes())

    # the supervisor's session stands in for an outside program (a peer of them all)
    subs = [run.session.declare_subscriber(k, on_sample) for k in seen]
    run.wait()
    for s in subs:
        s.undeclare()
    run.stop()
    recorded: dict[str, dict[int, bytes]] = {k: {} for k in seen}
    for m in read_recording(tmp_path / "relay.mcap").messages:
        if m.topic in recorded:
            recorded[m.topic][m.seq] = m.data
    for key, payloads in seen.items():
        assert len(recorded[key]) >= 290, key         # 3 s: a message every 10 ms
        assert len(payloads) > 50, key                # joined after the start, saw the rest
        for p in payloads:
            seq = json.loads(p)["seq"]
            assert recorded[key][seq] == p, (key, seq)     # the same bytes as recorded
