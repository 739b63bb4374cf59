"""The URDF generated from robots.toml is the same arm as the pinocchio
model built from it (an independent loader: pinocchio's URDF parser), and
the frame transforms of the recordings follow its frames."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robot_model.pinocchio_model import PinocchioArm
from robot_model.urdf import link_transforms, urdf
from v15base.errors import UserError


@pytest.mark.parametrize("robot", ["v15", "three-link"])
def test_the_urdf_loads_in_pinocchio_and_is_the_model(robot):
    model = pin.buildModelFromXML(urdf(robot))
    data = model.createData()
    arm = PinocchioArm(robot)
    assert model.nq == 3 and [model.names[i] for i in range(1, 4)] == ["joint1", "joint2", "joint3"]
    assert np.allclose(model.lowerPositionLimit, arm.robot.joint_min)
    assert np.allclose(model.upperPositionLimit, arm.robot.joint_max)
    model.gravity = arm.model.gravity
    rng = np.random.default_rng(3)
    tool = model.getFrameId("tool")
    for _ in range(20):
        q = rng.uniform(arm.robot.joint_min, arm.robot.joint_max)
        qd, qdd = rng.normal(size=3), rng.normal(size=3)
        assert np.allclose(pin.crba(model, data, q), arm.mass_matrix(q), atol=1e-12)
        assert np.allclose(pin.rnea(model, data, q, qd, qdd), arm.rnea(q, qd, qdd), atol=1e-10)
        pin.framesForwardKinematics(model, data, q)
        assert np.allclose(data.oMf[tool].translation, arm.tip_position(q), atol=1e-12)
        # the recorded transforms chain to the same tool point
        M = pin.SE3.Identity()
        for _parent, _child, xyz, (x, y, z, w) in link_transforms(robot, q):
            M = M * pin.SE3(pin.Quaternion(w, x, y, z).matrix(), np.array(xyz))
        assert np.allclose(M.translation, arm.tip_position(q), atol=1e-12)


def test_a_robot_without_three_joints_has_no_urdf():
    with pytest.raises(UserError, match="no URDF"):
        urdf("single-link")
