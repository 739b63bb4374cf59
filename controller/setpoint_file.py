"""Setpoint files: the planner's output, replayed by the file path planner
(docs/setpoint_files.md).

A header of ``#`` comment lines holding a TOML document (table
``[setpoints]`` with the format fields, any further tables as metadata),
then one line per planner period: time, the joint angles and optionally the
joint speeds, separated by spaces.

Reading refuses, naming the line, a file with a missing or extra column, a
non-numeric or non-finite value, time that does not increase by the period,
a wrong joint count, or a step between lines larger than the joints can
follow (the motor speed limit through the gear, from robots.toml), before
anything moves.

>>> import tempfile, os, numpy as np
>>> path = os.path.join(tempfile.mkdtemp(), "move.txt")
>>> t = np.arange(3) * 0.01
>>> q = np.array([[0.0, -0.78, -0.52], [0.001, -0.78, -0.52], [0.002, -0.78, -0.52]])
>>> write_setpoints(path, t, q, header={"robot": "v15", "period_s": 0.01})
>>> sp = read_setpoints(path)
>>> sp.q.shape, sp.header["robot"], sp.qd is None
((3, 3), 'v15', True)
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controller.follow_limits import CONTROLLER_PERIOD_S, follow_limits
from robot_model.parameters import ParameterError, Robot, load_robot
from v15base.errors import UserError
from v15base.out_folder import output_file
from v15base.text_file import parse_toml, read_text_file

__all__ = [
    "FORMAT",
    "SetpointFile",
    "SetpointFileError",
    "joint_step_limits",
    "read_setpoints",
    "toml_text",
    "write_setpoints",
]

FORMAT = "v15hil-setpoints"
VERSION = 1
MAX_BYTES = 64 * 1024 * 1024     # a file is at most 64 MiB (docs/setpoint_files.md)
MAX_LINES = 1_000_000            # data lines (10^4 s at 10 ms)
PERIOD_RANGE_S = (0.001, 1.0)    # period_s
MAX_ANGLE_RAD = 100.0            # |angle| and |speed| values (the joint limits are checked later)


class SetpointFileError(UserError, ValueError):
    """A setpoint file is malformed; the message names the file and line."""


@dataclass(frozen=True)
class SetpointFile:
    """A setpoint file's contents: t (N,), q (N, J), qd (N, J) or None, header."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray | None
    header: dict

    @property
    def period(self) -> float:
        return float(self.header["period_s"])

    @property
    def robot(self) -> str:
        return str(self.header["robot"])


# ---------------------------------------------------------------- TOML text


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if v is None:
        raise TypeError("TOML has no null; leave the key out")
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def toml_text(doc: dict, prefix: str = "") -> str:
    """A small TOML writer: scalars, arrays and nested tables (None dropped).

    >>> print(toml_text({"a": 1, "b": {"c": [1.5, 2.0]}}), end="")
    a = 1
    <BLANKLINE>
    [b]
    c = [1.5, 2.0]
    """
    lines, tables = [], []
    for k, v in doc.items():
        if v is None:
            continue
        if isinstance(v, dict):
            tables.append((k, v))
        else:
            lines.append(f"{_key(k)} = {_toml_value(v)}")
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v in tables:
        name = f"{prefix}.{_key(k)}" if prefix else _key(k)
        out += f"\n[{name}]\n" + toml_text(v, name)
    return out


def _key(k: str) -> str:
    k = str(k)
    if k and all(c.isalnum() or c in "_-" for c in k):
        return k
    return _toml_value(k)


# ---------------------------------------------------------------- limits


def joint_step_limits(robot_name: str, period: float) -> np.ndarray | None:
    """Largest joint-angle change per period the loop can follow
    (controller.follow_limits), times the period. None for a robot without
    drives in robots.toml (no bound known)."""
    lim = follow_limits(robot_name, period)
    return None if lim is None else lim.step


# ---------------------------------------------------------------- write


def write_setpoints(path, t, q, qd=None, header: dict | None = None,
                    controller_period_s: float | None = None) -> None:
    """Write a setpoint file atomically (a temporary file renamed over path).

    A trajectory the reader would refuse is not written (SetpointFileError
    naming the row): a value not finite, a posture outside the robot's joint
    range less the loop's margin or a step beyond the rule of
    :mod:`controller.follow_limits`.

    ``header`` must name the ``robot`` and may give ``period_s`` (default the
    spacing of t); anything else (problem, energy estimate, method, command)
    is kept as metadata. Nested dicts become TOML tables.
    """
    t = np.asarray(t, float).reshape(-1)
    q = np.asarray(q, float)
    if q.ndim != 2 or q.shape[0] != t.size:
        raise ValueError(f"q must be (N, J) with N = len(t) = {t.size}, got {q.shape}")
    if qd is not None:
        qd = np.asarray(qd, float)
        if qd.shape != q.shape:
            raise ValueError(f"qd must have the shape of q {q.shape}, got {qd.shape}")
    header = dict(header or {})
    if "robot" not in header:
        raise ValueError("the header must name the robot")
    period = float(header.pop("period_s", np.median(np.diff(t)) if t.size > 1 else 0.01))
    J = q.shape[1]
    _check_written(path, q, qd, str(header["robot"]), period, controller_period_s)
    columns = ["t"] + [f"q{j + 1}" for j in range(J)]
    if qd is not None:
        columns += [f"qd{j + 1}" for j in range(J)]
    fmt = {"format": FORMAT, "version": VERSION, "robot": str(header.pop("robot")),
           "period_s": period, "joints": J, "lines": int(t.size), "columns": columns}
    doc = {"setpoints": fmt}
    scalars = {k: v for k, v in header.items() if not isinstance(v, dict)}
    doc["setpoints"].update(scalars)
    doc.update({k: v for k, v in header.items() if isinstance(v, dict)})
    head = "".join(f"# {line}\n" if line else "#\n"
                   for line in toml_text(doc).strip("\n").split("\n"))
    data = np.column_stack([t, q] + ([qd] if qd is not None else []))
    body = "\n".join(" ".join(f"{x:.9g}" for x in row) for row in data) + "\n"
    path = output_file(path, "setpoint file")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=str(path.parent))
    except OSError as exc:
        raise SetpointFileError(f"{path}: cannot be written ({exc.strerror})") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(head + "#\n" + body)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):    # not written yet
            os.unlink(tmp)
        if isinstance(exc, OSError):                    # a full disk, a folder gone
            raise SetpointFileError(f"{path}: cannot be written ({exc.strerror or exc})") \
                from None
        raise


def _check_written(path, q, qd, robot: str, period: float, controller_period_s) -> None:
    if not np.all(np.isfinite(q)) or (qd is not None and not np.all(np.isfinite(qd))):
        k = int(np.nonzero(~np.isfinite(q).all(axis=1))[0][0]) if not np.all(np.isfinite(q)) \
            else int(np.nonzero(~np.isfinite(qd).all(axis=1))[0][0])
        raise SetpointFileError(f"{path}: not written: row {k + 1} holds a NaN or infinite value")
    r = load_robot(robot)
    cp = CONTROLLER_PERIOD_S if controller_period_s is None else float(controller_period_s)
    rule = follow_limits(r, min(period, cp)) if isinstance(r, Robot) \
        and q.shape[1] == r.n_joints else None
    bad = None if rule is None else rule.first_violation(q)
    if bad is not None:
        raise SetpointFileError(f"{path}: not written: row {bad[0] + 1}: {rule.describe(bad)}")


# ---------------------------------------------------------------- read


def read_setpoints(path, robot: str | None = None,
                   controller_period_s: float | None = None) -> SetpointFile:
    """Read and check a setpoint file (SetpointFileError names the line).

    :param robot: if given, the file must be for this robot.
    :param controller_period_s: the period of the controller that will apply
        the lines (default 10 ms, CPU_2's): the step rule of
        :mod:`controller.follow_limits` at the shorter of it and the file's period.
    """
    path = Path(path)
    text = read_text_file(path, MAX_BYTES, "a setpoint file", SetpointFileError)
    lines = text.splitlines()
    head, first_data = [], len(lines)
    for n, line in enumerate(lines):
        if line.startswith("#"):
            head.append(line[2:] if line.startswith("# ") else line[1:])
        elif line.strip():
            first_data = n
            break
    where = f"{path}"
    doc = parse_toml("\n".join(head), where, SetpointFileError, "header is ")
    fmt = doc.get("setpoints")
    if not isinstance(fmt, dict) or fmt.get("format") != FORMAT:
        raise SetpointFileError(f"{where}: line 1: not a setpoint file (header "
                                f"[setpoints] format = \"{FORMAT}\" missing)")
    for key in ("robot", "period_s", "joints", "columns"):
        if key not in fmt:
            raise SetpointFileError(f"{where}: header: [setpoints].{key} missing")
    if fmt.get("version") != VERSION:
        raise SetpointFileError(f"{where}: header: version {fmt.get('version')!r} "
                                f"is not {VERSION}")
    if not isinstance(fmt["robot"], str):
        raise SetpointFileError(f"{where}: header: robot = {fmt['robot']!r} is not a name")
    if robot is not None and fmt["robot"] != robot:
        raise SetpointFileError(f"{where}: header: file is for robot {fmt['robot']!r}, "
                                f"not {robot!r}")
    try:
        r = load_robot(str(fmt["robot"]))
    except ParameterError as exc:
        raise SetpointFileError(f"{where}: header: robot: {exc}") from None
    J = fmt["joints"]
    if isinstance(J, bool) or not isinstance(J, int):
        raise SetpointFileError(f"{where}: header: joints = {J!r} is not a whole number")
    if J != r.n_joints:
        raise SetpointFileError(f"{where}: header: joints = {J}, but robot {r.name!r} has "
                                f"{r.n_joints}")
    period = fmt["period_s"]
    if isinstance(period, bool) or not isinstance(period, (int, float)) or not period > 0:
        raise SetpointFileError(f"{where}: header: period_s = {period!r} is not positive")
    lo, hi = PERIOD_RANGE_S
    if not lo <= period <= hi:
        raise SetpointFileError(f"{where}: header: period_s = {period!r} is outside "
                                f"[{lo:g}, {hi:g}] s")
    period = float(period)
    promised = fmt.get("lines")
    if promised is not None and (isinstance(promised, bool) or not isinstance(promised, int)
                                 or not 1 <= promised <= MAX_LINES):
        raise SetpointFileError(f"{where}: header: lines = {promised!r} is not a whole number "
                                f"in [1, {MAX_LINES}]")
    cp = CONTROLLER_PERIOD_S if controller_period_s is None else float(controller_period_s)
    columns = fmt["columns"]
    if columns not in (_columns(J, False), _columns(J, True)):
        raise SetpointFileError(f"{where}: header: columns {columns!r} are not "
                                f"{_columns(J, False)} or {_columns(J, True)}")
    width = len(columns)
    rule = follow_limits(r, min(period, cp))
    rows, line_numbers = [], []
    for n in range(first_data, len(lines)):
        raw = lines[n].strip()
        if not raw or raw.startswith("#"):
            continue
        fields = raw.split()
        ln = n + 1
        if len(fields) != width:
            what = "missing" if len(fields) < width else "extra"
            raise SetpointFileError(f"{where}: line {ln}: {len(fields)} columns, expected "
                                    f"{width} ({' '.join(columns)}): {what} column")
        try:
            row = [float(x) for x in fields]
        except ValueError:
            raise SetpointFileError(f"{where}: line {ln}: not a number in {raw!r}") from None
        if not all(math.isfinite(x) for x in row):
            raise SetpointFileError(f"{where}: line {ln}: NaN or infinite value")
        if max(abs(x) for x in row[1:]) > MAX_ANGLE_RAD:
            raise SetpointFileError(f"{where}: line {ln}: a value beyond +-{MAX_ANGLE_RAD:g} "
                                    "rad (rad/s)")
        if rows:
            dt = row[0] - rows[-1][0]
            if dt <= 0:
                raise SetpointFileError(f"{where}: line {ln}: time {row[0]:g} does not "
                                        f"increase (previous {rows[-1][0]:g})")
            if abs(dt - period) > 1e-6 * max(1.0, period) + 1e-9:
                raise SetpointFileError(f"{where}: line {ln}: time step {dt:g} s is not "
                                        f"the period {period:g} s")
        if len(rows) >= MAX_LINES:
            raise SetpointFileError(f"{where}: line {ln}: more than {MAX_LINES} setpoint lines")
        rows.append(row)
        line_numbers.append(ln)
    if not rows:
        raise SetpointFileError(f"{where}: no setpoint lines")
    if "lines" in fmt and fmt["lines"] != len(rows):
        raise SetpointFileError(f"{where}: line {len(lines)}: {len(rows)} setpoint lines, the "
                                f"header promises {fmt['lines']} (truncated file?)")
    data = np.array(rows)
    if rule is not None:
        bad = rule.first_violation(data[:, 1:1 + J])
        if bad is not None:
            raise SetpointFileError(f"{where}: line {line_numbers[bad[0]]}: "
                                    f"{rule.describe(bad)}")
    qd = data[:, 1 + J:] if width > 1 + J else None
    header = dict(fmt)
    header.update({k: v for k, v in doc.items() if k != "setpoints"})
    return SetpointFile(data[:, 0], data[:, 1:1 + J], qd, header)


def _columns(J: int, with_speed: bool) -> list[str]:
    cols = ["t"] + [f"q{j + 1}" for j in range(J)]
    if with_speed:
        cols += [f"qd{j + 1}" for j in range(J)]
    return cols
