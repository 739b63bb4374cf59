"""The operator's commands from the page, each checked before any request
leaves, with the processes' own validation (nothing is re-implemented here):

- PI gains: :meth:`controller.pi_law.PiGains.validated` (ranges of K_P, K_I,
  the output limit, the period), and the run's fixed controller period;
- the controller law and the impedance parameters:
  :func:`controller.law.law_parameters` (for the impedance law
  :func:`controller.impedance.parameters.parameters_with` on the parameters
  CPU_2 reports running, as CPU_2 itself applies them);
- planners, their parameters and the planner period: CPU_1's own
  :class:`~controller.processes.cpu1.user_task.UserTask` run dry on a copy
  of the running planner (:func:`~controller.processes.cpu1.process.make_planner`
  builds it: joint limits, the speed limit, a setpoint file read and checked);
- binary inputs: the I/O emulator's input names; faults: the emulator's
  :class:`~io_emulator.fault_injection.FaultSpec`; the hand controller's axes -1..1.

Only what passes goes to the processes, which check again: a refusal there
(a switch in progress, a file the planner cannot start) comes back as the
command's error. Each command answers ``{"ok": true, ...}`` or
``{"ok": false, "error": reason}``.

>>> Operator.ACTIONS[:4]
('gains', 'sinewave', 'planner', 'planner_period')
"""

from __future__ import annotations

import csv
import logging
import signal
import threading
import time
from pathlib import Path

import numpy as np

from controller.impedance.adaptation import AdaptationParameters
from controller.impedance.parameters import ImpedanceParameters
from controller.law import law_names, law_parameters
from controller.pi_law import PiGains
from controller.processes.cpu1.file_planner import load_setpoint_file
from controller.processes.cpu1.path_planner import PlannerLimits
from controller.processes.cpu1.process import make_planner
from controller.processes.cpu1.user_task import UserTask
from experiments.fault_scenarios.scenario import catalogue_names, find_scenarios
from hil_interface.binary_io import input_name
from io_emulator.fault_injection import FaultSpec
from runtime.zenoh_layout import as_vector, request_all
from v15base.errors import UserError

log = logging.getLogger("v15.ui")  # v15base.log names the loggers

__all__ = ["Operator", "SETPOINT_SUFFIXES", "running_impedance"]

SETPOINT_SUFFIXES = (".sp", ".txt", ".csv")
ACK_PULSE_MS = 30           # error acknowledge: a pulse long enough for three latches
SCENARIO_LEAD_MS = 100      # a triggered scenario's onset: this far after now
HAND_FULL_SCALE_V = 10.0    # the hand controller's axes: volts / 10
MAX_COLLECT = 20000


def running_impedance(reported, period_s: float):
    """The impedance parameters CPU_2 reports (``law_parameters`` of its
    status, :meth:`ImpedanceParameters.as_dict`) as the object its law
    runs, or None (the defaults) if they are not a report of that form."""
    if not isinstance(reported, dict):
        return None
    try:
        a = reported["adaptation"]
        return ImpedanceParameters(
            m=np.asarray(reported["m"], float), b=np.asarray(reported["b"], float),
            k=np.asarray(reported["k"], float), period=period_s,
            pi=PiGains(K_P=np.asarray(reported["K_P"], float),
                       K_I=np.asarray(reported["K_I"], float), period=period_s),
            adaptation=None if a is None else AdaptationParameters(**a),
            command_velocity=reported["command_velocity"],
            integrator=reported["integrator"]).validated()
    except (KeyError, TypeError, ValueError, UserError):
        return None


class _DryRunSwitcher:
    """What the user task needs of the switch path planner, for a dry run: a
    new planner is started from the arm's posture (as the switch does), a
    parameter change goes to a copy of the running planner."""

    def __init__(self, active, q_now, switching: bool) -> None:
        self.active = active
        self.q_now = np.asarray(q_now, float)
        self.switching = switching

    def request(self, planner) -> None:
        planner.start(0, self.q_now)


class _Unrebuildable:
    """Stand-in for a running planner the dry run cannot copy (the file
    planner: its file stays CPU_1's)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def set(self, params: dict) -> None:
        raise UserError(f"set: the {self.name} planner has no live parameters here")

    def parameters(self) -> dict:
        return {}


class Operator:
    """The commands of one page server on one run (``bridge``: the Zenoh side)."""

    ACTIONS = ("gains", "sinewave", "planner", "planner_period", "hold", "hand", "hand_params",
               "estop", "acknowledge", "input", "force", "collect", "scenario", "controller",
               "impedance")

    def __init__(self, bridge, setpoints_dir: Path, data_dir: Path) -> None:
        self.bridge = bridge
        self.setpoints_dir = Path(setpoints_dir)
        self.data_dir = Path(data_dir)
        self.sent = {"cpu1": 0, "cpu2": 0, "cpu0": 0, "hardware": 0, "supervisor": 0}
        self.refused = 0
        self._lock = threading.Lock()

    # ---- the one entry ----

    def handle(self, msg: dict) -> dict:
        """A command of the page; never raises for bad input."""
        if not isinstance(msg, dict):
            return self._refuse("a command must be a JSON object")
        action = msg.get("action")
        if not isinstance(action, str) or action not in self.ACTIONS:
            return self._refuse(f"unknown action {action!r}; known: {', '.join(self.ACTIONS)}")
        if not self.bridge.connected:
            return self._refuse(f"{action}: the system is not running ({self.bridge.system_text})")
        try:
            out = getattr(self, f"_{action}")(msg)
        except UserError as exc:
            return self._refuse(f"{action}: {exc}")
        except (TypeError, ValueError, OverflowError, RecursionError) as exc:
            # a value of a shape no check foresaw: refused, and logged for the record
            log.warning("%s: refused a malformed value: %s: %s", action, type(exc).__name__, exc)
            return self._refuse(f"{action}: a value is malformed ({type(exc).__name__})")
        out.setdefault("ok", True)
        if not out["ok"]:
            with self._lock:
                self.refused += 1
        return out

    def _refuse(self, text: str) -> dict:
        with self._lock:
            self.refused += 1
        return {"ok": False, "error": text}

    def _ask(self, process: str, key: str, message: dict, timeout_s: float = 5.0) -> dict:
        with self._lock:
            self.sent[process] += 1
        reply = self.bridge.request(key, message, timeout_s)
        if not reply.get("ok", False):
            raise UserError(f"{process} refused: {reply.get('error', reply)}")
        return reply

    # ---- the controller row ----

    def _gains(self, msg: dict) -> dict:
        b = self.bridge
        if b.controller_name != "pi":
            raise UserError(f"the running controller is {b.controller_name!r}: only the PI law "
                            "takes gains")
        current = b.gains
        period_ms = msg.get("period_ms", b.controller_period_ms)
        if isinstance(period_ms, bool) or not isinstance(period_ms, (int, float)):
            raise UserError(f"period_ms = {period_ms!r}: expected a number of milliseconds")
        gains = PiGains(K_P=msg.get("K_P", current.K_P), K_I=msg.get("K_I", current.K_I),
                        period=float(period_ms) / 1000.0, limit=msg.get("limit", current.limit))
        try:
            gains = gains.validated()
        except (TypeError, ValueError):
            raise UserError("K_P, K_I: expected three numbers each") from None
        if abs(float(period_ms) - b.controller_period_ms) > 1e-9:
            raise UserError(f"period_ms = {period_ms:g}: the controller period of a running "
                            f"system is fixed at {b.controller_period_ms} ms (start a run with "
                            "--period-ms to change it)")
        self._ask("cpu2", b.layout.control("cpu2"), {
            "command": "parameters", "K_P": gains.K_P.tolist(), "K_I": gains.K_I.tolist(),
            "limit": gains.limit})
        b.gains = gains
        b.note("ui", "gains", f"PI gains K_P {gains.K_P.tolist()}, K_I {gains.K_I.tolist()}, "
                              f"limit {gains.limit}: applied from the next cycle")
        return {"ok": True, "K_P": gains.K_P.tolist(), "K_I": gains.K_I.tolist(),
                "limit": gains.limit}

    def _controller(self, msg: dict) -> dict:
        """Switch CPU_2's law (``name``: pi, impedance), optionally with
        ``params`` of the new law, checked by the law's own parameter code."""
        b = self.bridge
        name = msg.get("name")
        if name not in law_names():
            raise UserError(f"name = {name!r}: expected a controller law "
                            f"({', '.join(law_names())})")
        if name == b.controller_name:
            raise UserError(f"the {name} law is running already")
        switching = (b.cpu2 or {}).get("switching")
        if switching:
            raise UserError(f"a controller switch to {switching.get('to')!r} is in progress")
        params = msg.get("params") or {}
        if not isinstance(params, dict):
            raise UserError(f"params = {params!r}: expected an object of NAME: value")
        law_parameters(name, b.controller_period_ms / 1000.0, params)
        reply = self._ask("cpu2", b.layout.control("cpu2"),
                          {"command": "controller", "name": name, "params": params})
        b.note("ui", "controller", f"switching controller {b.controller_name} -> {name}"
               + (f" with {params}" if params else ""))
        return {"ok": True, "switching_to": name, "at_ms": reply.get("at_ms"),
                "parameters": reply.get("parameters")}

    def _impedance(self, msg: dict) -> dict:
        """New parameters of the running impedance law (``params``: m, b, k,
        b_z, adaptation, threshold_N, ... - docs/impedance.md), checked on
        top of the parameters CPU_2 reports, as CPU_2 applies them."""
        b = self.bridge
        params = msg.get("params")
        if not isinstance(params, dict) or not params:
            raise UserError("params: expected an object of impedance parameters (m, b, k, b_z, "
                            "adaptation, threshold_N, ...)")
        if b.controller_name != "impedance":
            raise UserError(f"the running controller is {b.controller_name!r}: switch to the "
                            "impedance law first")
        period_s = b.controller_period_ms / 1000.0
        law_parameters("impedance", period_s, params,
                       base=running_impedance((b.cpu2 or {}).get("law_parameters"), period_s))
        reply = self._ask("cpu2", b.layout.control("cpu2"),
                          {"command": "parameters", "law": "impedance", **params})
        b.note("ui", "controller", f"impedance parameters {params}: applied from the next cycle")
        return {"ok": True, "parameters": reply.get("parameters")}

    # ---- the path planner row ----

    def _dry_run(self, request: dict) -> dict:
        """CPU_1's user task, dry, on a copy of the running planner: the same
        checks as the real one (UserError naming what is wrong)."""
        b = self.bridge
        st = b.request(b.layout.user, {"command": "status"}, 5.0)
        if not st.get("ok"):
            raise UserError(f"cpu1 status: {st.get('error')}")
        limits = PlannerLimits(b.robot, int(st.get("period_ms", 10)))
        q_now = b.current_q()

        def make(name, params=None, setpoints=None):
            return make_planner(name, limits, q_now, b.robot, params, setpoints)

        name = st.get("planner")
        if name == "file":
            active = _Unrebuildable(name)
        else:
            active = make(name, dict(st.get("params") or {}))   # a sinewave's centre is given
        task = UserTask(_DryRunSwitcher(active, q_now, bool(st.get("switching"))), make,
                        int(st.get("period_ms", 10)), set_period=lambda p: None)
        out = task.handle(request)
        if not out.get("ok"):
            raise UserError(str(out.get("error")))
        return st

    def _send_user(self, request: dict) -> dict:
        self._dry_run(request)
        return self._ask("cpu1", self.bridge.layout.user, request)

    def _sinewave(self, msg: dict) -> dict:
        params = msg.get("params")
        if not isinstance(params, dict) or not params:
            raise UserError("params: expected an object of sinewave parameters (centre, "
                            "amplitude, frequency, phase)")
        st = self.bridge.cpu1
        if (st or {}).get("planner") == "sinewave":
            reply = self._send_user({"command": "set", "params": params})
            self.bridge.note("ui", "planner", f"sinewave parameters set: {params}")
            return {"ok": True, "planner": "sinewave", "params": reply.get("params")}
        reply = self._send_user({"command": "planner", "name": "sinewave", "params": params})
        self.bridge.note("ui", "planner", f"switching to the sinewave planner: {params}")
        return {"ok": True, "switching_to": reply.get("switching_to")}

    def setpoint_files(self) -> list[str]:
        """The setpoint files the chooser offers (names under the folder)."""
        d = self.setpoints_dir
        if not d.is_dir():
            return []
        return sorted(str(p.relative_to(d)) for p in d.rglob("*")
                      if p.is_file() and p.suffix in SETPOINT_SUFFIXES and len(p.parts) < 64)

    def offers(self, choice) -> bool:
        """True if ``choice`` is one of :meth:`setpoint_files` (checked on the
        one path, without walking the folder)."""
        if not isinstance(choice, str) or not choice:
            return False
        rel = Path(choice)
        if rel.is_absolute() or ".." in rel.parts or len(rel.parts) >= 64:
            return False
        if rel.suffix not in SETPOINT_SUFFIXES or str(rel) != choice:
            return False
        return (self.setpoints_dir / rel).is_file()

    def _planner(self, msg: dict) -> dict:
        name = msg.get("name")
        request = {"command": "planner", "name": name, "params": msg.get("params") or {}}
        if name == "file":
            choice = msg.get("setpoints")
            if not self.offers(choice):
                raise UserError(f"setpoint file {choice!r}: choose one of the files under "
                                f"{self.setpoints_dir} ({len(self.setpoint_files())} found)")
            request["setpoints"] = str((self.setpoints_dir / choice).resolve())
            # the one rule of a valid trajectory, before CPU_1 is asked (it checks again)
            load_setpoint_file(request["setpoints"], self.bridge.robot)
        reply = self._send_user(request)
        self.bridge.note("ui", "planner", f"switching to the {name} planner"
                         + (f" ({msg.get('setpoints')})" if name == "file" else ""))
        return {"ok": True, "switching_to": reply.get("switching_to")}

    def _hold(self, msg: dict) -> dict:
        return self._planner({"name": "hold"})

    def _planner_period(self, msg: dict) -> dict:
        request = {"command": "period", "period_ms": msg.get("period_ms")}
        reply = self._send_user(request)
        self.bridge.note("ui", "planner", f"planner period {reply.get('period_ms')} ms")
        return {"ok": True, "period_ms": reply.get("period_ms")}

    def _hand_params(self, msg: dict) -> dict:
        params = msg.get("params")
        if not isinstance(params, dict) or not params:
            raise UserError("params: expected an object of hand planner parameters")
        if (self.bridge.cpu1 or {}).get("planner") != "hand":
            raise UserError("the hand controller planner is not running (switch to it first)")
        reply = self._send_user({"command": "set", "params": params})
        return {"ok": True, "params": reply.get("params")}

    # ---- the world: hand controller, inputs, emergency stop, faults ----

    def _world(self, message: dict) -> dict:
        return self._ask("hardware", self.bridge.layout.world, message)

    def _hand(self, msg: dict) -> dict:
        axes = as_vector(msg.get("axes"), 6, "axes")
        bad = [i for i, a in enumerate(axes) if not -1.0 <= a <= 1.0]
        if bad:
            raise UserError(f"axes: axis {bad[0] + 1} = {axes[bad[0]]:g} is outside -1..1")
        self._world({"command": "hand_controller",
                     "volts": [round(a * HAND_FULL_SCALE_V, 6) for a in axes]})
        return {"ok": True, "axes": axes}

    def _input(self, msg: dict) -> dict:
        name = input_name(str(msg.get("name")))
        level = msg.get("level")
        if not isinstance(level, bool):
            raise UserError(f"level = {level!r}: expected true or false")
        self._world({"command": "input", "name": name, "level": level})
        self.bridge.inputs[name] = level
        self.bridge.note("ui", "input", f"binary input {name} {'on' if level else 'off'}")
        return {"ok": True, "name": name, "level": level}

    def _estop(self, msg: dict) -> dict:
        pressed = msg.get("pressed", True)
        if not isinstance(pressed, bool):
            raise UserError(f"pressed = {pressed!r}: expected true or false")
        out = self._input({"name": "emergency_stop", "level": pressed})
        self.bridge.note("ui", "message", "EMERGENCY STOP pressed" if pressed else
                         "emergency stop released: acknowledge the error to power the servos",
                         channel="dialogue")
        return out

    def _acknowledge(self, msg: dict) -> dict:
        if self.bridge.inputs.get("emergency_stop"):
            raise UserError("release the emergency stop first: an acknowledge does not clear a "
                            "stop that is still pressed")
        snippet = {"kind": "binary_input", "name": "error_acknowledge", "value": 1,
                   "duration_ms": ACK_PULSE_MS}
        FaultSpec.parse(snippet)
        self._world({"command": "faults", "faults": [snippet]})
        self.bridge.note("ui", "message", "error acknowledge", channel="dialogue")
        return {"ok": True}

    # ---- the F/T sensor ----

    FORCE_REQUESTS = ("OPEN", "CLOSE", "FTSREAD", "BIAS", "SELECT", "LOOPREAD")

    def _force(self, msg: dict) -> dict:
        req = msg.get("request")
        if req not in self.FORCE_REQUESTS:
            raise UserError(f"force request {req!r}; known: {', '.join(self.FORCE_REQUESTS)}")
        out = {"request": req}
        if req == "SELECT":
            tool = msg.get("tool")
            if isinstance(tool, bool) or not isinstance(tool, int) or not 0 <= tool <= 4:
                raise UserError(f"tool = {tool!r}: a tool number 0-4")
            out["tool"] = tool
        elif req == "BIAS":
            out["zero"] = bool(msg.get("zero", False))
        elif req == "LOOPREAD":
            enable = msg.get("enable")
            period = msg.get("period_ms", 10)
            if not isinstance(enable, bool):
                raise UserError(f"enable = {enable!r}: expected true or false")
            if isinstance(period, bool) or not isinstance(period, int) or not 1 <= period <= 1000:
                raise UserError(f"period_ms = {period!r}: whole milliseconds in 1..1000")
            out.update(enable=enable, period_ms=period)
        reply = self._ask("cpu0", self.bridge.layout.device("force"), out, 10.0)
        detail = {"SELECT": lambda: f" tool {out['tool']}",
                  "LOOPREAD": lambda: (f" on, every {out['period_ms']} ms" if out["enable"]
                                       else " off")}.get(req, lambda: "")()
        self.bridge.note("ui", "force", f"force sensor {req}{detail}")
        return dict(reply, ok=True)

    def _collect(self, msg: dict) -> dict:
        """A data dump of the force sensor into a CSV file of the data folder."""
        n, period = msg.get("n"), msg.get("period_ms", 10)
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_COLLECT:
            raise UserError(f"n = {n!r}: a number of samples in 1..{MAX_COLLECT}")
        if isinstance(period, bool) or not isinstance(period, int) or not 1 <= period <= 1000:
            raise UserError(f"period_ms = {period!r}: whole milliseconds in 1..1000")
        b = self.bridge
        with self._lock:
            self.sent["cpu0"] += 1
        timeout = 10.0 + n * period / 1000.0 * 4
        replies = request_all(b.session, b.layout.dump, {"device": "force", "n": n,
                                                         "period_ms": period}, timeout)
        bad = [r for r in replies if not r.get("ok")]
        if bad or not replies:
            raise UserError("cpu0 refused the data dump: "
                            + (str(bad[0].get("error")) if bad else "no reply"))
        self.data_dir.mkdir(parents=True, exist_ok=True)
        name = time.strftime("ft-%Y%m%d-%H%M%S")
        path = self.data_dir / f"{name}.csv"
        k = 1
        while path.exists():
            k += 1
            path = self.data_dir / f"{name}-{k}.csv"
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t_ms", "fx_N", "fy_N", "fz_N", "tx_Nm", "ty_Nm", "tz_Nm", "tool"])
            for r in sorted(replies, key=lambda r: r.get("index", 0)):
                rec = r.get("record") or {}
                w.writerow([rec.get("t_ms")] + list(rec.get("wrench") or [None] * 6)
                           + [rec.get("tool")])
        b.note("ui", "force", f"F/T data: {len(replies)} samples every {period} ms in {path}")
        return {"ok": True, "file": path.name, "path": str(path), "samples": len(replies)}

    # ---- fault injection ----

    def _scenario(self, msg: dict) -> dict:
        """A catalogue scenario's injections, from now on: its onset
        SCENARIO_LEAD_MS after now, the others at their offsets from it."""
        name = msg.get("name")
        if name not in catalogue_names():
            raise UserError(f"scenario {name!r}: not in the catalogue ({', '.join(catalogue_names())})")
        sc = find_scenarios([name])[0]
        b = self.bridge
        onset = b.t_ms + SCENARIO_LEAD_MS
        shift = onset - sc.onset.at_ms
        faults, later = [], []
        for inj in sc.injections:
            if inj.action == "delay":
                raise UserError(f"{name}: a setpoint-path delay is configured when a run starts; "
                                f"run it with `v15 faults {name}`")
            if inj.action in ("kill", "stop") and b.run is None:
                raise UserError(f"{name}: it signals {inj.process}, which only the supervisor of "
                                "the run can do (start the system from `v15 ui` to use it)")
            if inj.action in ("fault", "input"):
                snippet = dict(inj.fault, start_ms=inj.at_ms + shift)
                FaultSpec.parse(snippet)
                faults.append(snippet)
            else:
                later.append((inj.at_ms + shift, inj, sc))
        if faults:
            self._world({"command": "faults", "faults": faults})
        if later:
            threading.Thread(target=self._act_later, args=(later,), daemon=True,
                             name="ui-scenario").start()
        b.note("ui", "scenario", f"fault scenario {name} from t = {onset} ms: "
                                 f"{sc.description}; expected: {sc.expected}")
        return {"ok": True, "name": name, "onset_ms": onset,
                "faults": faults, "actions": [i.action for _, i, _ in later],
                "expected": sc.expected}

    def _act_later(self, actions) -> None:
        """Process signals and operator requests of a scenario at their time
        (the run's time stamp)."""
        b = self.bridge
        for at, inj, sc in sorted(actions, key=lambda a: a[0]):
            while b.t_ms < at and b.connected:
                time.sleep(0.005)
            if not b.connected:
                return
            try:
                if inj.action in ("kill", "stop"):
                    sig = signal.SIGKILL if inj.action == "kill" else signal.SIGSTOP
                    with self._lock:
                        self.sent["supervisor"] += 1
                    b.run.kill(inj.process, sig)
                    b.note("ui", "scenario", f"{sig.name} sent to {inj.process}")
                elif inj.action == "planner":
                    # deliberately not checked here: the scenario tests CPU_1's own refusal
                    p = inj.planner
                    req = {"command": "planner", "name": p["name"], "params": p.get("params", {})}
                    if "setpoints" in p:
                        req["setpoints"] = str(sc.resolve(p["setpoints"]))
                    with self._lock:
                        self.sent["cpu1"] += 1
                    reply = b.request(b.layout.user, req, 10.0)
                    b.note("ui", "scenario", f"operator: switch planner to {p['name']}: "
                           + ("accepted" if reply.get("ok") else f"refused: {reply.get('error')}"))
            except Exception as exc:  # noqa: BLE001 - reported on the page, the server goes on
                log.info("scenario %s: %s failed", sc.name, inj.action, exc_info=True)
                b.note("ui", "error", f"scenario {sc.name}: {inj.action}: {exc}")
