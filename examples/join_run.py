"""Join a running v15 system from another program: watch CPU_2's state and ask the hardware."""
import json, sys, threading
import zenoh

args = [int(a) for a in sys.argv[1:]] or [7447]     # v15 run --base-port N (or the five ports)
ports = args if len(args) > 1 else range(args[0], args[0] + 5)   # N .. N+4: every session
conf = zenoh.Config()
conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{p}" for p in ports]))
conf.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(conf) as session:
    states, done = [], threading.Event()

    def on_state(sample):
        states.append((str(sample.encoding), json.loads(sample.payload.to_bytes())))
        if len(states) == 5:
            done.set()
    sub = session.declare_subscriber("v15/cpu2/state", on_state)
    done.wait(30)
    for encoding, s in states[:5]:
        print(f"t = {s['t_ms']} ms  q = {s['q']}  mode {s['mode']}  ({encoding})")
    for reply in session.get("v15/hardware/world", payload=json.dumps({"command": "status"})):
        print("hardware:", json.loads(reply.ok.payload.to_bytes()))
    sub.undeclare()
