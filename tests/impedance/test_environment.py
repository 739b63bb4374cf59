"""The scenario plant keeps its contact environment through resets and logs
the contact force at the FMU's 1 ms step."""

import numpy as np
import pytest

from experiments.impedance.environment import EnvironmentPlant
from v15base.errors import UserError


def test_environment_survives_reset_and_contact_is_logged():
    env = {"surface_enabled": True, "surface_height": 2.0, "hanging_mass": 1.0,
           "hanging_release_time": 0.0105}
    with EnvironmentPlant("v15", environment=env) as plant:
        plant.reset(q_start=[0.7853, -0.7853, -1.0])
        assert plant.read(["surface_height", "hanging_mass"]) == [2.0, 1.0]
        plant.step(0.010)
        # the tool point is far below a surface at 2 m: pressed up hard
        assert len(plant.log.t) == 10
        np.testing.assert_allclose(plant.log.t, 0.001 * np.arange(1, 11))
        assert np.all(plant.log.force > 1e4)
        assert plant.outputs().tool_force[2] == pytest.approx(
            plant.outputs().contact_force[2] - 9.81, abs=1e-6)     # the weight still hangs
        plant.step(0.010)
        assert plant.outputs().tool_force[2] == pytest.approx(
            plant.outputs().contact_force[2], abs=1e-6)            # released at 10.5 ms


def test_unknown_environment_parameter_is_refused():
    with pytest.raises(UserError, match="servo_voltage"):
        EnvironmentPlant("v15", environment={"servo_voltage": 1.0})
