"""The direct closed loop: the controller's law on a bare Plant, without the
I/O emulation, under the timing convention of one control cycle - the model
the planner's energy evaluation uses (docs/runtime.md, "Which runner").

Cycle k runs at t_k = k * T (T the controller period, whole ms):

1. the encoders are read: the measured joint angles are those of the plant
   at t_k (quantised by the 16-bit counters: floor of motor angle times counts
   per radian, through the software encoder and the transmission matrix);
2. setpoint row k (the setpoint *for* t_k) is applied together with them;
3. the law's servo counts are written to the D/A at t_k, in the same instant
   of virtual time (the computation takes no virtual time);
4. the D/A value is held (zero-order hold) over [t_k, t_k + T): the plant
   integrates T with constant amplifier input K_DAC * counts.

So there is no delay between the encoder read and the D/A write, and the
setpoint of row k first influences the plant on [t_k, t_{k+1}). The servos are
enabled from t_0. :func:`closed_loop_cycle` is that cycle in one function;
:func:`direct_closed_loop` loops it over a setpoint array on a bare Plant and
agrees with the in-process runner (:mod:`station.in_process`: the controller
talking to the emulated I/O cards through registers) to the last bit when the
runner starts homed at the plant's start posture.

Two paths, one result. The Python loop (``compiled=False``) is the reference.
With the PI law the cycles run compiled: the law, the encoder model and the
FMU calls of every cycle in one C function (``station/c/direct_loop.c``), so
a 20 s run costs the plant's own stepping and almost nothing else. Nothing is
duplicated as data: the C loop is handed the law's gains, direction matrix and
integral, the encoder model's scale, zero counts and joint-angle matrix
(robots.toml, read through robot_model.parameters and the hardware
parameters), and the Plant's own fmi2 entry points, value references and input
buffer (:meth:`plant_fmu.plant.Plant.raw_fmi2`). It reproduces the Python
loop's arithmetic in the same order, so the two agree to the last bit
(tests/planner/test_evaluation_fast_path.py).

The shared library is built on first use with the system C compiler (as the
plant FMU is) into the build folder, named after a hash of its source and
flags. Without a compiler :func:`available` is False and the Python loop runs.

>>> available()                                  # doctest: +SKIP
True
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import subprocess
import tempfile
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from fmpy.fmi1 import FMICallException

from controller.calibration import calibration
from controller.joint_angles import JointAngles
from controller.pi_law import PiLaw
from plant_fmu.build import BuildError, build_dir, c_compiler, fmi_headers
from v15base.errors import UserError

__all__ = ["CompiledLoopError", "DirectResult", "EncoderModel", "available", "closed_loop_cycle",
           "direct_closed_loop", "supports"]


class EncoderModel:
    """Measured joint angles from the plant's motor angles the way the cards'
    counters and the software encoder produce them, zeroed at a known posture
    (the in-process runner's ``homing="skip"``)."""

    def __init__(self, robot, q_known: Sequence[float], motor_angle0: Sequence[float]) -> None:
        self.counts_per_rad = calibration(robot).encoder_counts_per_rev / (2.0 * math.pi)
        self.angles = JointAngles.for_robot(robot)
        self.zero_counts = [math.floor(m * self.counts_per_rad) for m in motor_angle0]
        self.angles.set_posture(q_known, [0, 0, 0])

    def measured(self, motor_angle: Sequence[float]) -> np.ndarray:
        c = [math.floor(m * self.counts_per_rad) - c0
             for m, c0 in zip(motor_angle, self.zero_counts)]
        return self.angles.angles(c)


def closed_loop_cycle(law, plant, setpoint, measured_q, period_ms: int, K_DAC: float) -> np.ndarray:
    """One cycle of the convention: law on (setpoint, measured at t_k), D/A
    written at t_k and held while the plant integrates one period."""
    counts = law.update(setpoint, measured_q)
    plant.set_inputs(servo_voltage=[K_DAC * float(c) for c in counts], servo_enable=True)
    plant.step(period_ms / 1000.0)
    return counts


@dataclass(frozen=True)
class DirectResult:
    t: np.ndarray             # (n,) s, cycle times
    q_measured: np.ndarray    # (n, 3) at t_k, as the controller saw them
    q_true: np.ndarray        # (n, 3) plant truth at t_k
    servo_counts: np.ndarray  # (n, 3) written at t_k
    current: np.ndarray       # (n, 3) plant truth at t_k
    energy_total: np.ndarray  # (n + 1,) plant truth at t_k, and at the end
    overcurrent: bool         # the amplifier current limit was reached at a cycle time


def direct_closed_loop(setpoints, plant, law, period_ms: int = 10, quantize: bool = True,
                       q_known: Sequence[float] | None = None,
                       compiled: bool | None = None) -> DirectResult:
    """The closed-loop model without the I/O emulation: the law and a Plant
    (already reset to its start posture, at rest) under the cycle convention.

    :param setpoints: (n, 3) joint angle setpoints, row k for cycle k.
    :param quantize: measure through the encoder model (as the controller
        does) rather than the plant's exact joint angles.
    :param q_known: the posture the encoders are zeroed at (the in-process
        runner's q_start; default: the plant's joint angles now).
    :param compiled: run the cycles in C (:func:`run_compiled`, the
        same results to the last bit); None (default) when the law is a
        PiLaw and the loop can be built, False for the Python loop below (the
        reference), True to insist.
    """
    sp = np.asarray(setpoints, dtype=float)
    if sp.ndim != 2 or sp.shape[1] != 3 or not np.all(np.isfinite(sp)):
        raise UserError(f"setpoints: expected a finite (n, 3) array, got shape {sp.shape}")
    K_DAC = calibration(plant.robot).K_DAC
    o = plant.outputs()
    q0 = o.q if q_known is None else np.asarray(q_known, dtype=float)
    enc = EncoderModel(plant.robot, q0, o.motor_angle) if quantize else None
    # one FMI call per cycle for what the loop needs (overcurrent is latched:
    # read once at the end)
    probe = plant.probe([f"q[{j}]" for j in (1, 2, 3)] + [f"motor_angle[{j}]" for j in (1, 2, 3)]
                        + [f"current[{j}]" for j in (1, 2, 3)] + ["energy_total"])
    n = len(sp)
    qm = np.empty((n, 3)); qt = np.empty((n, 3)); cur = np.empty((n, 3))
    counts = np.empty((n, 3), dtype=np.int64); energy = np.empty(n + 1)
    t = np.arange(n) * period_ms / 1000.0
    if _use_compiled(law, plant, compiled):
        run_compiled(np.ascontiguousarray(sp), plant, law, period_ms, K_DAC, enc,
                        probe.value_references, qm, qt, counts, cur, energy)
        return DirectResult(t, qm, qt, counts, cur, energy, bool(plant.outputs().overcurrent))
    v = probe.read()
    for k in range(n):
        qt[k] = v[0:3]
        cur[k] = v[6:9]
        energy[k] = v[9]
        qm[k] = enc.measured(v[3:6]) if enc is not None else v[0:3]
        counts[k] = closed_loop_cycle(law, plant, sp[k], qm[k], period_ms, K_DAC)
        v = probe.read()
    energy[n] = v[9]
    return DirectResult(t, qm, qt, counts, cur, energy, bool(plant.outputs().overcurrent))


def _use_compiled(law, plant, compiled: bool | None) -> bool:
    if compiled is False:
        return False
    if not supports(law, plant):
        if compiled:
            raise UserError(f"the compiled loop runs the PI law on a Plant only, not "
                            f"{type(law).__name__} on {type(plant).__name__}")
        return False
    # insisting: run_compiled raises CompiledLoopError if it cannot be built
    return True if compiled else available()


# ---------------------------------------------------------------- the compiled path

SOURCE = Path(__file__).with_name("c") / "direct_loop.c"
# no -ffast-math, no contraction: the loop must round exactly as Python does
CFLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math",
          "-Wall", "-Wextra", "-Werror")
_CALLS = {1: "fmi2GetReal", 2: "fmi2SetReal", 3: "fmi2SetBoolean", 4: "fmi2DoStep"}


class CompiledLoopError(RuntimeError):
    """The compiled loop could not be built or loaded."""


class _DirectLoop(ctypes.Structure):
    # mirrors DirectLoop in direct_loop.c, field for field
    _fields_ = [
        ("component", ctypes.c_void_p),
        ("get_real", ctypes.c_void_p),
        ("set_real", ctypes.c_void_p),
        ("set_boolean", ctypes.c_void_p),
        ("do_step", ctypes.c_void_p),
        ("probe_vr", ctypes.c_void_p),
        ("input_vr", ctypes.c_void_p),
        ("input_buf", ctypes.c_void_p),
        ("n_inputs", ctypes.c_size_t),
        ("enable_vr", ctypes.c_void_p),
        ("enable_buf", ctypes.c_void_p),
        ("enable_pending", ctypes.c_int32),
        ("t", ctypes.c_double),
        ("h", ctypes.c_double),
        ("K_DAC", ctypes.c_double),
        ("quantize", ctypes.c_int32),
        ("counts_per_rad", ctypes.c_double),
        ("c0", ctypes.c_double * 3),
        ("K", (ctypes.c_double * 3) * 3),
        ("offset", ctypes.c_double * 3),
        ("kp", ctypes.c_double * 3),
        ("ki", ctypes.c_double * 3),
        ("d", (ctypes.c_double * 3) * 3),
        ("dt", ctypes.c_double),
        ("limit", ctypes.c_double),
        ("integral", ctypes.c_double * 3),
        ("last_output", ctypes.c_int64 * 3),
        ("failed_cycle", ctypes.c_int64),
        ("failed_call", ctypes.c_int32),
        ("failed_status", ctypes.c_int32),
    ]


_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_error: str | None = None
_warned = False


def _build() -> Path:
    try:
        cc = c_compiler()
        headers = fmi_headers()
    except BuildError as exc:
        raise CompiledLoopError(str(exc)) from None
    if not SOURCE.exists():
        raise CompiledLoopError(f"{SOURCE} is missing")
    h = hashlib.sha256(SOURCE.read_bytes())
    h.update(" ".join((cc,) + CFLAGS).encode())
    out_dir = build_dir()
    lib = out_dir / f"direct_loop-{h.hexdigest()[:16]}.so"
    if lib.exists():
        return lib
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=".direct_loop-", suffix=".so")
    os.close(fd)
    try:
        cmd = [cc, *CFLAGS, "-I", str(headers), "-o", tmp, str(SOURCE), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise CompiledLoopError(f"C build failed:\n{' '.join(cmd)}\n{proc.stderr}")
        os.replace(tmp, lib)        # atomic: a parallel worker never loads half a file
        for stale in out_dir.glob("direct_loop-*.so"):
            if stale != lib:
                stale.unlink(missing_ok=True)   # built from an older source
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


def _library() -> ctypes.CDLL:
    global _lib, _error
    with _lock:
        if _lib is None and _error is None:
            try:
                lib = ctypes.CDLL(str(_build()))
                f = lib.direct_loop_run
                f.argtypes = [ctypes.POINTER(_DirectLoop), ctypes.c_void_p, ctypes.c_int64]\
                    + [ctypes.c_void_p] * 5
                f.restype = ctypes.c_int
                _lib = lib
            except (CompiledLoopError, OSError) as exc:
                _error = str(exc)
        if _lib is None:
            raise CompiledLoopError(_error)
        return _lib


def available() -> bool:
    """Whether the compiled loop can be used (builds it on the first call;
    warns once, naming the reason, when it cannot)."""
    global _warned
    try:
        _library()
    except CompiledLoopError as exc:
        if not _warned:
            _warned = True
            warnings.warn(f"compiled closed loop unavailable, using the Python loop: {exc}",
                          RuntimeWarning, stacklevel=2)
        return False
    return True


def supports(law, plant=None) -> bool:
    """The compiled loop implements exactly controller.pi_law.PiLaw, on a
    plant that hands out its fmi2 entry points (plant_fmu.plant.Plant)."""
    return type(law) is PiLaw and (plant is None or callable(getattr(plant, "raw_fmi2", None)))


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def run_compiled(sp: np.ndarray, plant, law, period_ms: int, K_DAC: float, encoder, probe_vr,
                 qm: np.ndarray, qt: np.ndarray, counts: np.ndarray, cur: np.ndarray,
                 energy: np.ndarray) -> None:
    """Run the cycles of ``sp`` (C-contiguous (n, 3) float64) and fill the
    preallocated result arrays, as the Python loop of direct_closed_loop
    does; the plant's time and the law's integral and last output end where
    the Python loop would leave them.

    :param encoder: an EncoderModel, or None (exact angles).
    :param probe_vr: the value references of q[1..3], motor_angle[1..3],
        current[1..3], energy_total.
    """
    n = sp.shape[0]
    for name, a, shape, dtype in (("setpoints", sp, (n, 3), np.float64),
                                  ("q_measured", qm, (n, 3), np.float64),
                                  ("q_true", qt, (n, 3), np.float64),
                                  ("counts", counts, (n, 3), np.int64),
                                  ("current", cur, (n, 3), np.float64),
                                  ("energy", energy, (n + 1,), np.float64)):
        if a.shape != shape or a.dtype != dtype or not a.flags.c_contiguous:
            raise ValueError(f"{name}: expected a C-contiguous {np.dtype(dtype)} array of "
                             f"shape {shape}")
    if len(probe_vr) != 10:
        raise ValueError(f"probe_vr: expected 10 value references, got {len(probe_vr)}")
    lib = _library()
    raw = plant.raw_fmi2()
    g = law.gains
    p = _DirectLoop()
    p.component = raw.component
    p.get_real, p.set_real = raw.get_real, raw.set_real
    p.set_boolean, p.do_step = raw.set_boolean, raw.do_step
    probe = (ctypes.c_uint * 10)(*probe_vr)
    p.probe_vr = ctypes.addressof(probe)
    p.input_vr = ctypes.addressof(raw.input_vr)
    p.input_buf = ctypes.addressof(raw.input_buf)
    p.n_inputs = len(raw.input_vr)
    p.enable_vr = ctypes.addressof(raw.enable_vr)
    p.enable_buf = ctypes.addressof(raw.enable_buf)
    p.enable_pending = 0 if raw.servo_enable else 1
    p.t = plant.time
    p.h = period_ms / 1000.0
    p.K_DAC = float(K_DAC)
    p.quantize = encoder is not None
    if encoder is not None:
        p.counts_per_rad = encoder.counts_per_rad
        p.c0[:] = [float(c) for c in encoder.zero_counts]
        for j in range(3):
            p.K[j][:] = [float(x) for x in encoder.angles.K[j]]
        p.offset[:] = [float(x) for x in encoder.angles.offset]
    p.kp[:] = [float(x) for x in g.K_P]
    p.ki[:] = [float(x) for x in g.K_I]
    for i in range(3):
        p.d[i][:] = [float(x) for x in law.direction[i]]
    p.dt = 1.0 if g.integral == "sum" else float(g.period)
    p.limit = float(g.limit)
    p.integral[:] = [float(x) for x in law.integral]
    p.last_output[:] = [int(x) for x in law.last_output]
    status = lib.direct_loop_run(ctypes.byref(p), _ptr(sp), n, _ptr(qm), _ptr(qt),
                                 _ptr(counts), _ptr(cur), _ptr(energy))
    # leave the plant and the law as the Python loop would
    plant.raw_fmi2_advanced(p.t, servo_enable=raw.servo_enable or not p.enable_pending)
    # PiLaw's state is its integral (a list of floats) and its last output
    law._integral = [float(x) for x in p.integral]
    law.last_output = np.array(p.last_output, dtype=np.int64)
    if status != 0:
        # what fmpy raises for the same refused call in the Python loop
        raise FMICallException(function=_CALLS.get(p.failed_call, "?"), status=p.failed_status)
