"""Which robot a model is built on: a robot of robots.toml by name, or a
robot file (the format of a truth file, docs/validation.md: one robot table
at the top level with ``base``; what ``v15 identify`` writes). Planning and
prediction take it through ``--robot NAME|FILE`` and ``robot = ...`` in a
problem file; the controller keeps the robot of robots.toml the file starts
from (``io_robot``: its I/O figures, gains, transmission).

>>> resolve_robot("v15").name
'v15'
"""

from __future__ import annotations

from pathlib import Path

from planner.validation.truth import load_truth
from robot_model.parameters import io_owner, load_robot, robot_names
from v15base.errors import UserError
from v15base.text_file import regular_file

__all__ = ["controller_robot", "resolve_robot"]

_cache: dict = {}


def resolve_robot(spec, relative_to=None):
    """The Robot of a name of robots.toml or of a robot file (a path; relative
    to the folder ``relative_to`` if given and the path is relative). The
    file is read again when it changes. UserError names what is wrong."""
    spec = str(spec)
    if spec in robot_names():
        return load_robot(spec)
    path = Path(spec)
    if relative_to is not None and not path.is_absolute():
        path = Path(relative_to) / path
    if not path.exists():
        raise UserError(f"robot {spec!r}: not a robot of robots.toml ({', '.join(robot_names())}) "
                        "and no such robot file")
    regular_file(path)                  # a FIFO or a device: refused before it is read
    key = (str(path.resolve()), path.stat().st_mtime_ns)
    if key not in _cache:
        try:
            _cache[key] = load_truth(str(path)).robot
        except UserError as exc:
            raise UserError(str(exc).replace("truth file", "robot file", 1)) from None
    return _cache[key]


def controller_robot(robot) -> str:
    """The robots.toml robot whose controller and I/O a robot runs with: a
    robot file's base, or the robot of robots.toml that owns the I/O table a
    robots.toml variant inherits."""
    name = getattr(robot, "io_robot", "") or robot.name
    return io_owner(name) if name in robot_names() else name
