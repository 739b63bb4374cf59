"""The arm as a URDF, generated from robots.toml (``v15 urdf``): the same
joint placements, link masses, mass centres and inertias as the FMU and the
pinocchio model, with primitive shapes for the 3D view (a cylinder along
each joint axis, a cylinder from each joint to the next, a box at the tool).

Link and joint names: ``base_link`` -> ``joint1`` -> ``link1`` -> ``joint2``
-> ``link2`` -> ``joint3`` -> ``link3`` -> ``tool_joint`` (fixed) -> ``tool``.
The recordings' frame transforms (``<p>/hardware/transforms``,
docs/recording_format.md) use the same frame names, so a 3D view given the
URDF moves it with the recorded joint angles.

>>> xml = urdf("v15")
>>> xml.count("<joint ") , 'type="revolute"' in xml
(4, True)
>>> [round(x, 3) for x in link_transforms("v15", [0.0, 0.0, 0.0])[0][2]]
[0.0, 0.0, 0.4]
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from robot_model.parameters import Robot, load_robot
from v15base.errors import UserError

__all__ = ["FRAMES", "JointFrames", "link_transforms", "quaternion_rpy", "urdf"]

FRAMES = ("base_link", "link1", "link2", "link3", "tool")


def _robot(robot) -> Robot:
    r = load_robot(robot) if isinstance(robot, str) else robot
    if not isinstance(r, Robot):
        raise UserError(f"robot {getattr(r, 'name', robot)!r}: no URDF (not a three-joint arm)")
    return r


def _f(x: float) -> str:
    return repr(float(x))


def _v(xs) -> str:
    return " ".join(_f(x) for x in xs)


def _rpy_quaternion(rpy) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (0.5 * float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _turned(wxyz: tuple[float, float, float, float], angle) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation ``wxyz`` followed by a turn of ``angle``
    about the resulting frame's own z axis."""
    qw, qx, qy, qz = wxyz
    h = 0.5 * float(angle)
    bw, bz = math.cos(h), math.sin(h)
    # (qw, qx, qy, qz) * (bw, 0, 0, bz)
    return (qx * bw + qy * bz, qy * bw - qx * bz, qz * bw + qw * bz, qw * bw - qz * bz)


def quaternion_rpy(rpy, yaw_extra: float = 0.0) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation Rz(yaw) Ry(pitch) Rx(roll) followed by a
    rotation of ``yaw_extra`` about the resulting frame's own z axis (a
    revolute-z joint at angle q): R(rpy) Rz(q)."""
    return _turned(_rpy_quaternion(rpy), yaw_extra)


class JointFrames:
    """The arm's frame tree (:data:`FRAMES`) with what does not move worked
    out once: the translations parent -> child of joints 1-3 and the tool
    point, the rotations R(rpy) of the joint placements. Per sample only
    each joint's turn about its z axis is left (two trigonometric calls and
    eight products a joint); the numbers are those of :func:`quaternion_rpy`
    to the last bit (the same operations in the same order)."""

    def __init__(self, robot) -> None:
        kin = _robot(robot).kinematics
        self.translations = tuple(tuple(float(x) for x in xyz)
                                  for xyz in (*kin.joint_xyz[:3], kin.tool_xyz))
        self.placements = tuple(_rpy_quaternion(kin.joint_rpy[j]) for j in range(3))

    def rotations(self, q) -> tuple[tuple[float, float, float, float], ...]:
        """Rotation quaternions (x, y, z, w) parent -> child of joints 1-3 at
        joint angles ``q`` (the tool's is the identity)."""
        a, b, c = self.placements
        return _turned(a, q[0]), _turned(b, q[1]), _turned(c, q[2])


def link_transforms(robot, q) -> list[tuple[str, str, tuple, tuple]]:
    """The arm's frame tree at joint angles ``q``: (parent, child, translation
    (x, y, z) m, rotation quaternion (x, y, z, w)) for joint 1, 2, 3 and the
    tool point - the transform from the parent frame to the child frame."""
    frames = JointFrames(robot)
    rotations = (*frames.rotations(q), (0.0, 0.0, 0.0, 1.0))
    return [(FRAMES[j], FRAMES[j + 1], frames.translations[j], rotations[j]) for j in range(4)]


def _cylinder_between(a, b, radius: float, colour: str) -> str:
    """A visual cylinder from point a to point b of a link frame."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-6:
        return ""
    u = d / length
    # rotate z onto u: pitch about y, then yaw about z (fixed axes: rpy = (0, pitch, yaw))
    pitch = math.acos(max(-1.0, min(1.0, float(u[2]))))
    yaw = math.atan2(float(u[1]), float(u[0]))
    mid = 0.5 * (a + b)
    return (f'    <visual><origin xyz="{_v(mid)}" rpy="0.0 {_f(pitch)} {_f(yaw)}"/>'
            f'<geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>'
            f'<material name="{colour}"/></visual>\n')


def urdf(robot="v15") -> str:
    """The URDF text of ``robot`` (primitive shapes; inertial data exact)."""
    r = _robot(robot)
    kin, links = r.kinematics, r.links
    lo, hi = r.joint_min, r.joint_max
    tau = np.asarray(r.drives.tau_max, float) / np.abs(np.diag(np.asarray(r.drives.motor_to_joint)))
    colours = {"grey": "0.6 0.6 0.6 1", "orange": "0.95 0.55 0.1 1", "dark": "0.2 0.2 0.2 1"}
    parts = [f'<?xml version="1.0"?>\n<!-- generated from robot_model/robots.toml by '
             f'robot_model/urdf.py (v15 urdf); do not edit -->\n<robot name={quoteattr(r.name)}>\n']
    for name, rgba in colours.items():
        parts.append(f'  <material name="{name}"><color rgba="{rgba}"/></material>\n')
    # base: a pedestal up to joint 1
    parts.append('  <link name="base_link">\n')
    parts.append(_cylinder_between([0, 0, 0], kin.joint_xyz[0], 0.12, "dark"))
    parts.append('  </link>\n')
    for j in range(3):
        name = FRAMES[j + 1]
        m, c, i = float(links.mass[j]), links.com[j], links.inertia[j]
        parts.append(f'  <link name="{name}">\n'
                     f'    <inertial><origin xyz="{_v(c)}" rpy="0 0 0"/><mass value="{_f(m)}"/>'
                     f'<inertia ixx="{_f(i[0])}" iyy="{_f(i[1])}" izz="{_f(i[2])}" '
                     f'ixy="{_f(i[3])}" ixz="{_f(i[4])}" iyz="{_f(i[5])}"/></inertial>\n')
        # the joint's housing: a short cylinder along its z axis
        parts.append(f'    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry>'
                     f'<cylinder radius="0.09" length="0.2"/></geometry>'
                     f'<material name="grey"/></visual>\n')
        nxt = kin.joint_xyz[j + 1] if j < 2 else kin.tool_xyz
        parts.append(_cylinder_between([0, 0, 0], nxt, 0.06, "orange"))
        parts.append('  </link>\n')
        parts.append(f'  <joint name="joint{j + 1}" type="revolute">\n'
                     f'    <parent link="{FRAMES[j]}"/><child link="{name}"/>\n'
                     f'    <origin xyz="{_v(kin.joint_xyz[j])}" rpy="{_v(kin.joint_rpy[j])}"/>\n'
                     f'    <axis xyz="0 0 1"/>\n'
                     f'    <limit lower="{_f(lo[j])}" upper="{_f(hi[j])}" effort="{_f(tau[j])}" '
                     f'velocity="10.0"/>\n  </joint>\n')
    parts.append('  <link name="tool">\n    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry>'
                 '<box size="0.06 0.06 0.06"/></geometry><material name="dark"/></visual>\n'
                 '  </link>\n')
    parts.append(f'  <joint name="tool_joint" type="fixed">\n    <parent link="link3"/>'
                 f'<child link="tool"/>\n    <origin xyz="{_v(kin.tool_xyz)}" rpy="0 0 0"/>\n'
                 f'  </joint>\n</robot>\n')
    return "".join(parts)
