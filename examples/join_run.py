"""Join a running v15 system from another program: watch CPU_2's state and ask the hardware."""
import json, sys, threading
import zenoh

creds, *args = sys.argv[1:]          # the run's credentials file (v15 run --credentials FILE)
ports = [int(a) for a in args] if len(args) > 1 else range(int(args[0]), int(args[0]) + 5)
user, password = open(creds).read().strip().split(":", 1)      # USER:PASSWORD, mode 0600
conf = zenoh.Config()                # every session of the run, N .. N+4 (or the five ports)
conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{p}" for p in ports]))
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("transport/auth/usrpwd", json.dumps(
    {"user": user, "password": password, "dictionary_file": creds}))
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
