"""The plant FMU in Co-Simulation, through fmpy: a lean stepping interface for
the hardware emulator, the planner and the tests.

One FMU instance per :class:`Plant`; inputs and outputs are moved with one FMI
call each, through preallocated buffers (the fmpy "efficient loop" pattern).

>>> with Plant() as plant:                              # doctest: +SKIP
...     plant.set_inputs(servo_voltage=(0, 0, 0), servo_enable=True)
...     plant.step(0.010)
...     round(plant.outputs().q[1], 4)
-0.7853
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2False, fmi2True

from plant_fmu.build import fmu_path
from robot_model.parameters import Robot, load_robot
from plant_fmu.variables import parameter_values, real_variables

__all__ = ["Plant", "PlantError", "PlantOutputs", "Probe", "RawFmi2", "SampledPlant"]

_REAL_OUTPUTS = [v.name for v in real_variables() if v.causality == "output"]
_BOOL_OUTPUTS = ["overcurrent", "brake_engaged"]
# plant input bounds (docs/plant_fmu.md): a larger value is refused before it reaches the FMU
FORCE_EXT_MAX_N = 1000.0      # |force_ext| per component: a hard push, twice the drives' hold
SERVO_VOLTAGE_MAX_V = 100.0   # |servo_voltage|: the amplifier clips its input at v_in_max


class PlantError(RuntimeError):
    """The FMU refused a call; the message names the call and the reason."""


@dataclass(frozen=True)
class PlantOutputs:
    """One sample of the plant's outputs (arrays are per joint / per axis)."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    motor_angle: np.ndarray
    motor_speed: np.ndarray
    current: np.ndarray
    motor_torque: np.ndarray
    energy: np.ndarray
    tip_position: np.ndarray
    contact_force: np.ndarray
    tool_force: np.ndarray
    energy_total: float
    energy_dissipated: float
    energy_net: float
    energy_quiescent: float
    energy_external: float
    kinetic_energy: float
    potential_energy: float
    current_peak: np.ndarray    # the largest |armature current| since the reset, every step
    overcurrent: bool
    brake_engaged: bool


@dataclass(frozen=True)
class RawFmi2:
    """The instance's fmi2 entry points and input buffers, for a master loop
    in compiled code (station/direct_loop.py) that steps the FMU without a
    Python call per cycle. Addresses are plain ints; the buffers are the
    Plant's own, so inputs written through them are what ``set_inputs`` keeps.
    """

    component: int
    get_real: int              # fmi2GetReal
    set_real: int              # fmi2SetReal
    set_boolean: int           # fmi2SetBoolean
    do_step: int               # fmi2DoStep
    input_vr: ctypes.Array     # servo_voltage[1..3], force_ext[1..3]
    input_buf: ctypes.Array    # their values (c_double * 6)
    enable_vr: ctypes.Array    # servo_enable
    enable_buf: ctypes.Array   # c_int * 1
    servo_enable: bool         # servo power as last set


_UNPACKED: dict[tuple[str, int, int], Path] = {}


def _unpacked(fmu: Path) -> tuple[Path, object]:
    st = fmu.stat()
    key = (str(fmu), st.st_mtime_ns, st.st_size)
    if key not in _UNPACKED:
        _UNPACKED[key] = unpacked_copy(fmu)
    d = _UNPACKED[key]
    return d, read_model_description(str(d))


def unpacked_copy(fmu: Path) -> Path:
    """The FMU unpacked once per build and reused (docs/plant_fmu.md): the
    folder ``v15-fmu-<first 16 hex digits of the file's SHA-256>`` in the
    temporary directory, shared by every process and every later run, so a
    run leaves no folder behind and a rebuilt FMU gets a folder of its own.
    A copy is unpacked into a private folder first and renamed into place, so
    no process sees a half-unpacked one."""
    digest = hashlib.sha256(Path(fmu).read_bytes()).hexdigest()[:16]
    target = Path(tempfile.gettempdir()) / f"v15-fmu-{digest}"
    if (target / "modelDescription.xml").is_file():
        return target
    tmp = Path(tempfile.mkdtemp(prefix=f".v15-fmu-{digest}-"))
    try:
        extract(str(fmu), unzipdir=str(tmp))
        try:
            os.rename(tmp, target)
        except OSError:
            # another process renamed its copy into place first
            if not (target / "modelDescription.xml").is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


class Plant:
    """A Co-Simulation instance of ReisV15.fmu for one robot parameter set.

    :param robot: a robot name of robots.toml or a :class:`Robot`.
    :param q_start: initial joint angles (default: the pick-and-place start).
    :param overrides: FMU parameter name -> value, applied after the robot's.
    """

    def __init__(
        self,
        robot: str | Robot = "v15",
        q_start: Sequence[float] | None = None,
        qd_start: Sequence[float] | None = None,
        overrides: dict[str, float | bool] | None = None,
        fmu: Path | None = None,
        instance_name: str = "plant",
    ) -> None:
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self._fmu_file = Path(fmu) if fmu else fmu_path()
        self._dir, self._md = _unpacked(self._fmu_file)
        self._vr = {v.name: v.valueReference for v in self._md.modelVariables}
        self._types = {v.name: v.type for v in self._md.modelVariables}
        self._fmu = FMU2Slave(
            guid=self._md.guid,
            unzipDirectory=str(self._dir),
            modelIdentifier=self._md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self._fmu.instantiate()
        self._in_vr = self._vr_array([f"servo_voltage[{k}]" for k in (1, 2, 3)]
                                     + [f"force_ext[{k}]" for k in (1, 2, 3)])
        self._in_buf = (ctypes.c_double * 6)()
        self._enable_vr = self._vr_array(["servo_enable"])
        self._enable_buf = (ctypes.c_int * 1)()
        self._out_vr = self._vr_array(_REAL_OUTPUTS)
        self._out_buf = (ctypes.c_double * len(_REAL_OUTPUTS))()
        self._out_np = np.frombuffer(self._out_buf, dtype=np.float64)
        self._bout_vr = self._vr_array(_BOOL_OUTPUTS)
        self._bout_buf = (ctypes.c_int * 2)()
        self._slices = {}
        i = 0
        for name in _REAL_OUTPUTS:
            base = name.split("[")[0]
            lo, _ = self._slices.get(base, (i, i))
            self._slices[base] = (lo, i + 1)
            i += 1
        self._closed = False
        self._values_key = self._values = None
        self.reset(q_start=q_start, qd_start=qd_start, overrides=overrides)

    def _vr_array(self, names: list[str]):
        arr = (ctypes.c_uint * len(names))()
        for i, n in enumerate(names):
            arr[i] = self._vr[n]
        return arr

    def _check(self, fname: str, status: int) -> None:
        if status > 1:
            raise PlantError(f"{fname} refused (status {status})")

    # ---- lifecycle ----

    def reset(self, q_start=None, qd_start=None, overrides=None) -> None:
        """Start again from rest (or the given state), time 0."""
        key = (None if q_start is None else tuple(float(x) for x in q_start),
               None if qd_start is None else tuple(float(x) for x in qd_start))
        if self._values_key != key:        # the planner resets from one start, run after run
            self._values = parameter_values(self.robot, q_start, qd_start)
            self._values_key = key
        values = dict(self._values)
        values.update(overrides or {})
        self._fmu.reset()
        self._fmu.setupExperiment(startTime=0.0)
        self._set_start_values(values)
        self._fmu.enterInitializationMode()
        self._fmu.exitInitializationMode()
        self._t = 0.0
        self._servo_enable = False
        self._in_buf[:] = [0.0] * 6

    def _set_start_values(self, values: dict) -> None:
        reals = [(self._vr[n], float(v)) for n, v in values.items() if self._types.get(n) == "Real"]
        bools = [(self._vr[n], bool(v)) for n, v in values.items() if self._types.get(n) == "Boolean"]
        unknown = [n for n in values if n not in self._types]
        if unknown:
            raise PlantError(f"not variables of the plant FMU: {', '.join(unknown)}")
        if reals:
            self._fmu.setReal([r for r, _ in reals], [v for _, v in reals])
        if bools:
            self._fmu.setBoolean([r for r, _ in bools], [v for _, v in bools])

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._fmu.terminate()
            self._fmu.freeInstance()

    def __enter__(self) -> "Plant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- stepping ----

    @property
    def time(self) -> float:
        return self._t

    def set_inputs(
        self,
        servo_voltage: Sequence[float] | None = None,
        servo_enable: bool | None = None,
        force_ext: Sequence[float] | None = None,
    ) -> None:
        """Set the amplifier inputs (V), servo power and the tool-point force (N);
        a value not finite or beyond its bound (FORCE_EXT_MAX_N,
        SERVO_VOLTAGE_MAX_V) is refused with PlantError, the inputs unchanged."""
        if servo_voltage is not None:
            v = [float(x) for x in servo_voltage]
            if not (abs(v[0]) <= SERVO_VOLTAGE_MAX_V and abs(v[1]) <= SERVO_VOLTAGE_MAX_V
                    and abs(v[2]) <= SERVO_VOLTAGE_MAX_V):
                raise PlantError(f"servo_voltage {v} V: not finite or beyond "
                                 f"+-{SERVO_VOLTAGE_MAX_V:g} V")
        if force_ext is not None:
            f = [float(x) for x in force_ext]
            if not (abs(f[0]) <= FORCE_EXT_MAX_N and abs(f[1]) <= FORCE_EXT_MAX_N
                    and abs(f[2]) <= FORCE_EXT_MAX_N):
                raise PlantError(f"force_ext {f} N: not finite or beyond "
                                 f"+-{FORCE_EXT_MAX_N:g} N")
            self._in_buf[3:6] = f
        if servo_voltage is not None:
            self._in_buf[0:3] = v
        status = self._fmu.fmi2SetReal(self._fmu.component, self._in_vr, 6, self._in_buf)
        self._check("fmi2SetReal", status)
        if servo_enable is not None and bool(servo_enable) != self._servo_enable:
            self._servo_enable = bool(servo_enable)
            self._enable_buf[0] = fmi2True if servo_enable else fmi2False
            self._check("fmi2SetBoolean", self._fmu.fmi2SetBoolean(
                self._fmu.component, self._enable_vr, 1, self._enable_buf))

    def step(self, dt: float) -> None:
        """Advance by dt seconds (inputs held)."""
        self._fmu.fmi2DoStep(self._fmu.component, self._t, dt, fmi2True)
        self._t += dt

    def outputs(self) -> PlantOutputs:
        """The plant's outputs now (two FMI calls)."""
        self._fmu.fmi2GetReal(self._fmu.component, self._out_vr, len(_REAL_OUTPUTS), self._out_buf)
        self._fmu.fmi2GetBoolean(self._fmu.component, self._bout_vr, 2, self._bout_buf)
        o = self._out_np.copy()
        s = self._slices

        def arr(name):
            lo, hi = s[name]
            return o[lo:hi]

        def val(name):
            return float(o[s[name][0]])

        return PlantOutputs(
            t=self._t, q=arr("q"), qd=arr("qd"), motor_angle=arr("motor_angle"),
            motor_speed=arr("motor_speed"), current=arr("current"),
            motor_torque=arr("motor_torque"), energy=arr("energy"),
            tip_position=arr("tip_position"), contact_force=arr("contact_force"),
            tool_force=arr("tool_force"), energy_total=val("energy_total"),
            energy_dissipated=val("energy_dissipated"), energy_net=val("energy_net"),
            energy_quiescent=val("energy_quiescent"), energy_external=val("energy_external"),
            kinetic_energy=val("kinetic_energy"),
            potential_energy=val("potential_energy"), current_peak=arr("current_peak"),
            overcurrent=bool(self._bout_buf[0]), brake_engaged=bool(self._bout_buf[1]),
        )

    def probe(self, names: Sequence[str]) -> "Probe":
        """A preallocated reader of the named Real variables: ``probe.read()``
        returns them in one FMI call as a numpy array (reused by the next read)."""
        try:
            vrs = [self._vr[n] for n in names]
        except KeyError as exc:
            raise PlantError(f"no variable {exc.args[0]!r} in the plant FMU") from None
        return Probe(self._fmu, vrs)

    def read(self, names: Sequence[str]) -> list[float]:
        """Any Real variables by name (slower than outputs(); for occasional reads)."""
        try:
            vrs = [self._vr[n] for n in names]
        except KeyError as exc:
            raise PlantError(f"no variable {exc.args[0]!r} in the plant FMU") from None
        return self._fmu.getReal(vrs)

    # ---- compiled master loops ----

    def raw_fmi2(self) -> RawFmi2:
        """The fmi2 entry points and buffers of this instance (see RawFmi2).
        After stepping through them, call :meth:`raw_fmi2_advanced`."""
        dll = self._fmu.dll

        def addr(name):
            return ctypes.cast(getattr(dll, name), ctypes.c_void_p).value

        component = self._fmu.component
        component = component.value if isinstance(component, ctypes.c_void_p) else component
        return RawFmi2(component, addr("fmi2GetReal"), addr("fmi2SetReal"),
                       addr("fmi2SetBoolean"), addr("fmi2DoStep"), self._in_vr, self._in_buf,
                       self._enable_vr, self._enable_buf, self._servo_enable)

    def raw_fmi2_advanced(self, t: float, servo_enable: bool) -> None:
        """A compiled loop stepped the instance to time t (s), leaving servo
        power as given; the wrapper takes over from there."""
        self._t = float(t)
        self._servo_enable = bool(servo_enable)

    # ---- FMU state ----

    def get_state(self):
        """An opaque snapshot (fmi2GetFMUstate) plus the wrapper's own state."""
        return (self._fmu.getFMUstate(), self._t, self._servo_enable, list(self._in_buf))

    def set_state(self, snapshot) -> None:
        state, t, enable, inputs = snapshot
        self._fmu.setFMUstate(state)
        self._t, self._servo_enable = t, enable
        self._in_buf[:] = inputs

    def free_state(self, snapshot) -> None:
        self._fmu.freeFMUstate(snapshot[0])


class Probe:
    """Reads a fixed set of Real variables with one FMI call into one buffer."""

    def __init__(self, fmu: FMU2Slave, vrs: list[int]) -> None:
        self._fmu = fmu
        self._n = len(vrs)
        self.value_references = tuple(vrs)
        self._vr = (ctypes.c_uint * self._n)(*vrs)
        self._buf = (ctypes.c_double * self._n)()
        self.values = np.frombuffer(self._buf, dtype=np.float64)

    def read(self) -> np.ndarray:
        self._fmu.fmi2GetReal(self._fmu.component, self._vr, self._n, self._buf)
        return self.values


class SampledPlant(Plant):
    """A Plant whose outputs are fetched from the FMU once per state (until
    the next input, step, reset or restored state): the emulator's encoders
    and A/D channels, the hardware's plant truth and the in-process runner's
    truth record read the same sample at t_k instead of asking the FMU again.
    The arrays of the outputs are shared between those readers: read them,
    do not write them."""

    _sample = None

    def outputs(self):
        o = self._sample
        if o is None:
            o = self._sample = super().outputs()
        return o

    def set_inputs(self, *args, **kwargs):
        self._sample = None
        super().set_inputs(*args, **kwargs)

    def step(self, dt):
        self._sample = None
        super().step(dt)

    def reset(self, *args, **kwargs):
        self._sample = None
        super().reset(*args, **kwargs)

    def set_state(self, snapshot):
        self._sample = None
        super().set_state(snapshot)

    def raw_fmi2_advanced(self, t: float, servo_enable: bool) -> None:
        self._sample = None
        super().raw_fmi2_advanced(t, servo_enable)
