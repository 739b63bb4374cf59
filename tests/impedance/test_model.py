"""The reference model on its own, against the continuous second-order
model: the exact discretisation is exact at the sample instants for a force
held over each period; the Euler step is first-order accurate and refused
where it rings."""

import numpy as np
import pytest

from controller.impedance.model import ImpedanceModel, euler_stable
from controller.impedance.parameters import ImpedanceParameters, parameters_with
from v15base.errors import UserError
from .conftest import PERIOD, model_step


def run_model(model, force, n, x_cart=(0.0, 0.0, 0.0)):
    model.reset([0.0, 0.0, 0.0])
    return np.array([model.step([0.0, 0.0, force], x_cart, [0.0] * 3, PERIOD)[2]
                     for _ in range(n)])


@pytest.mark.parametrize("b", [20.0, 130.0, 3000.0])
def test_exact_step_matches_continuous_model(b):
    m, k, F = 20.0, 200.0, 25.0
    model = ImpedanceModel(m, b, k)
    z = run_model(model, F, 1500)
    t = PERIOD * np.arange(1, 1501)            # the state after step i is at (i + 1) dt
    np.testing.assert_allclose(z, model_step(t, m, b, k, F), atol=1e-8)
    if b < 1000:                               # settled within the 15 s
        assert z[-1] == pytest.approx(F / k, rel=1e-3)


def test_cart_moves_the_model_like_a_force_k_times_the_step():
    m, b, k = 20.0, 20.0, 200.0
    model = ImpedanceModel(m, b, k)
    z = run_model(model, 0.0, 800, x_cart=(0.0, 0.0, -0.2))
    t = PERIOD * np.arange(1, 801)
    np.testing.assert_allclose(z, model_step(t, m, b, k, -0.2 * k), atol=1e-9)


def test_axes_are_independent():
    model = ImpedanceModel([10.0, 20.0, 40.0], 100.0, [100.0, 200.0, 400.0])
    model.reset([1.0, 2.0, 3.0])
    for _ in range(3000):
        x = model.step([5.0, 0.0, -8.0], [1.0, 2.0, 3.0], [0.0] * 3, PERIOD)
    np.testing.assert_allclose(x, [1.05, 2.0, 2.98], atol=1e-6)


def test_euler_is_first_order_accurate():
    m, b, k, F = 20.0, 130.0, 200.0, 25.0
    t = PERIOD * np.arange(1, 801)
    exact = model_step(t, m, b, k, F)
    err = np.abs(run_model(ImpedanceModel(m, b, k, "euler"), F, 800) - exact).max()
    # one step's error is O(dt^2) of the curvature; over the response O(dt)
    assert 1e-6 < err < 5 * PERIOD * F / k


def test_euler_stability_limit():
    # semi-implicit Euler: det = 1 - b dt / m; alternates for b dt / m > 1
    assert euler_stable(20.0, 130.0, 200.0, PERIOD)
    assert not euler_stable(20.0, 3000.0, 200.0, PERIOD)      # b dt / m = 1.5
    with pytest.raises(UserError, match="rings or diverges"):
        parameters_with(ImpedanceParameters(integrator="euler"), {"b": 3000})
    with pytest.raises(UserError, match="rings or diverges"):       # adaptation's raise too
        parameters_with(ImpedanceParameters(integrator="euler"), {"adaptation": True})


def test_new_parameters_keep_the_state():
    model = ImpedanceModel(20.0, 20.0, 200.0)
    model.reset([0.0, 0.0, 0.0])
    for _ in range(50):
        model.step([0.0, 0.0, 25.0], [0.0] * 3, [0.0] * 3, PERIOD)
    x, v = model.x.copy(), model.v.copy()
    model.set_parameters(20.0, 500.0, 200.0)
    np.testing.assert_array_equal(model.x, x)
    np.testing.assert_array_equal(model.v, v)
    x1 = model.step([0.0, 0.0, 25.0], [0.0] * 3, [0.0] * 3, PERIOD)
    assert abs(x1[2] - x[2]) <= abs(v[2]) * PERIOD + 25.0 / 20.0 * PERIOD ** 2
