"""JSON Schemas of the recorded channels (MCAP schema encoding
``jsonschema``): every field of the payloads of docs/zenoh_layout.md typed
and described, so that Foxglove (and any JSON Schema tool) knows what a
channel holds. A field a message may or may not carry is described but not
required; fields beyond the described ones are allowed (a planner may add
its own information to a setpoint).

>>> name, schema = schema_for("v15/cpu2/state")
>>> name, schema["properties"]["q"]["description"]
('v15hil.State', 'measured joint angles 1-3 (rad)')
"""

from __future__ import annotations

__all__ = ["schema_for", "SCHEMAS"]


def _num(d: str) -> dict:
    return {"type": "number", "description": d}


def _int(d: str) -> dict:
    return {"type": "integer", "description": d}


def _bool(d: str) -> dict:
    return {"type": "boolean", "description": d}


def _str(d: str, enum=None) -> dict:
    s = {"type": "string", "description": d}
    if enum:
        s["enum"] = list(enum)
    return s


def _vec(n: int | None, d: str, item="number") -> dict:
    s = {"type": "array", "items": {"type": item}, "description": d}
    if n is not None:
        s["minItems"] = s["maxItems"] = n
    return s


def _obj(title: str, description: str, props: dict, required=("t_ms", "seq")) -> dict:
    return {"$schema": "http://json-schema.org/draft-07/schema#", "title": title,
            "description": description, "type": "object", "properties": props,
            "required": [r for r in required if r in props]}


_T = _int("the run's 1 ms time stamp: ms since the start (t = 0)")
_SEQ = _int("the publisher's message count on this topic, from 1")

SETPOINT = _obj("v15hil.Setpoint", "CPU_1's setpoint for CPU_2's next control cycle", {
    "t_ms": _T,
    "q": _vec(3, "joint angle setpoint, joints 1-3 (rad)"),
    "qd": {"type": ["array", "null"], "items": {"type": "number"}, "minItems": 3, "maxItems": 3,
           "description": "joint velocity setpoint (rad/s), or null when the planner gives none"},
    "state_ms": {"type": ["integer", "null"],
                 "description": "t_ms of the last controller state the planner knew (ms), or null"},
    "planner": _str("the planner that made it (hold, sinewave, file, hand)"),
    "row": _int("file planner: the setpoint file's data row (1-based)"),
    "file_t": _num("file planner: the row's time in the file (s)"),
    "finished": _bool("file planner: set after the file's last row"),
    "x": _vec(3, "hand planner: the Cartesian tool setpoint (m, base frame)"),
    "deflection": _vec(6, "hand planner: the hand controller's axes x, y, z, roll, pitch, yaw"),
    "seq": _SEQ,
}, ("t_ms", "q", "planner", "seq"))

LAW_STATE = {"type": "object", "description": "impedance law only: its state in this cycle",
             "properties": {
                 "x_command": _vec(3, "tool position commanded (m, base frame)"),
                 "x_desired": _vec(3, "tool position desired (m, base frame)"),
                 "x_measured": _vec(3, "tool position measured (m, base frame)"),
                 "force": _vec(3, "sensed force (N, base axes)"),
                 "b": _vec(3, "damping per axis (kg/s)"),
                 "fresh_force": _bool("a new force sample arrived this cycle"),
                 "ik_residual": _num("inverse kinematics residual (m)")}}

STATE = _obj("v15hil.State", "CPU_2's state after one control cycle", {
    "t_ms": _T,
    "cycle": _int("control cycle number, from 1"),
    "q": _vec(3, "measured joint angles 1-3 (rad)"),
    "setpoint": _vec(3, "setpoint applied in this cycle (rad)"),
    "fresh": _bool("a new setpoint arrived for this cycle"),
    "servo_counts": _vec(3, "servo driver counts written (D/A counts, -2048..2047)", "integer"),
    "servo_on": _bool("servo enable relays commanded closed"),
    "faults": _int("latched fault bits (docs/faults.md)"),
    "mode": _str("master sequence mode (enabling, homing, running, fault, ...)"),
    "homed": _vec(3, "per joint: its angle is known", "boolean"),
    "stale": _int("cycles so far without a fresh setpoint"),
    "planner_alive": _bool("CPU_1 is alive"),
    "law": _str("the controller law that ran (pi, impedance)"),
    "holding": _bool("the controller holds the arm (not the planner's setpoint)"),
    "law_state": LAW_STATE,
    "seq": _SEQ,
}, ("t_ms", "cycle", "q", "setpoint", "servo_counts", "mode", "seq"))

PLANT = _obj("v15hil.Plant", "plant truth from the FMU every 10 ms (not what the controller "
             "measures)", {
    "t_ms": _T,
    "q": _vec(3, "joint angles 1-3 (rad)"),
    "qd": _vec(3, "joint velocities 1-3 (rad/s)"),
    "motor_speed": _vec(3, "motor speeds (rad/s)"),
    "current": _vec(3, "armature currents (A)"),
    "motor_torque": _vec(3, "motor torques (N m)"),
    "energy_J": _num("energy drawn from the supply since the start (J)"),
    "servo_powered": _bool("servo power on (relays closed, no card fault)"),
    "brake_engaged": _bool("brakes of joints 2 and 3 holding"),
    "overcurrent": _bool("an amplifier is at its current limit"),
    "seq": _SEQ,
}, ("t_ms", "q", "qd", "seq"))

DEVICE = {
    "motor": _obj("v15hil.MotorData", "CPU_0 motor state server: a LOOPREAD sample", {
        "t_ms": _T,
        "current_A": _vec(3, "armature currents from the RTI-600 current monitors (A)"),
        "motor_speed_rad_s": _vec(3, "motor speeds from the tachometers (rad/s)"),
        "joint_velocity_rad_s": _vec(3, "joint velocities through the transmission (rad/s)"),
        "seq": _SEQ}),
    "rti600": _obj("v15hil.Rti600Data", "CPU_0 RTI-600 server: a LOOPREAD sample", {
        "t_ms": _T,
        "channels": _vec(None, "A/D channels read (0-31)", "integer"),
        "codes": _vec(None, "12-bit codes, one per channel", "integer"),
        "volts": _vec(None, "volts, one per channel"),
        "seq": _SEQ}),
    "hand": _obj("v15hil.HandData", "CPU_0 hand controller server: a LOOPREAD sample", {
        "t_ms": _T,
        "volts": _vec(6, "axis voltages x, y, z, roll, pitch, yaw (V)"),
        "axes": _vec(6, "axes = V / 10"),
        "seq": _SEQ}),
    "force": _obj("v15hil.ForceData", "CPU_0 force sensor server: a LOOPREAD sample", {
        "t_ms": _T,
        "wrench": _vec(6, "fx, fy, fz (N), tx, ty, tz (N m) in the selected tool frame"),
        "raw": _vec(8, "the eight raw gauge values", "integer"),
        "tool": _int("selected tool frame, 0-4"),
        "seq": _SEQ}),
}

EVENT = _obj("v15hil.Event", "an event of a process: start, power, faults, operator messages, "
             "exits", {
    "t_ms": _T,
    "process": _str("the process (hardware, cpu0, cpu1, cpu2, supervisor)"),
    "kind": _str("started, finished, power, fault, message, planner, planner_lost, planner_back, "
                 "lost, refused, servo_off, exit, start, error, controller, ..."),
    "text": _str("the event in words"),
    "channel": _str("message: the operator channel (status, dialogue, ...)"),
    "servo_powered": _bool("power: servo power on after the event"),
    "cut_at_ms": _int("power: the watchdog's power cut time (ms)"),
    "fault": {"type": ["string", "integer"], "description": "fault: the fault"},
    "fault_t_ms": _int("fault: when it was latched (ms)"),
    "setpoint": _vec(3, "planner_lost: the setpoint held (rad)"),
    "process_lost": _str("lost: the process whose liveliness token disappeared"),
    "exited": _str("exit: the process that exited"),
    "exit_code": {"type": ["integer", "null"], "description": "exit: its exit code"},
    "epoch_monotonic": _num("start: t = 0 on the host's monotonic clock (s)"),
    "wall_clock": _str("start: the wall clock at the start (ISO 8601)"),
    "planner": _str("planner: the path planner active after the event (hold, sinewave, file, "
                    "hand, ...)"),
    "controller": _str("controller: the new law"),
    "stage": _str("controller: opening or running"),
    "ticks": _int("finished: lockstep ticks run"),
    "safe_stop": _bool("power: the hardware's own safe stop cut the power"),
    "server": _str("fault: the process whose register server or batched writes failed"),
    "sample_seq": _int("refused: the refused force sample's sequence number"),
    "setpoint_seq": _int("refused: the refused setpoint's sequence number"),
    "period_ms": _int("period: the planner period (ms)"),
    "device": _str("device_lost: the sensor device (CPU_0's)"),
    "lost": _int("device_lost: the samples lost so far"),
    "seq": _SEQ,
}, ("t_ms", "process", "kind", "text", "seq"))

SCHEMAS = {"setpoint": SETPOINT, "state": STATE, "plant": PLANT, "events": EVENT,
           **{f"{d}/data": s for d, s in DEVICE.items()}}


def schema_for(topic: str) -> tuple[str, dict]:
    """(schema name, JSON Schema) of a recorded topic ``<p>/<proc>/<what>``."""
    parts = topic.split("/")
    if parts[-1] == "events":
        return EVENT["title"], EVENT
    if parts[-1] == "data" and len(parts) >= 2 and parts[-2] in DEVICE:
        s = DEVICE[parts[-2]]
        return s["title"], s
    s = SCHEMAS.get(parts[-1])
    if s is not None:
        return s["title"], s
    generic = _obj("v15hil.Message", f"messages of {topic}", {"t_ms": _T, "seq": _SEQ})
    return f"v15hil.Message.{parts[-1]}", generic
