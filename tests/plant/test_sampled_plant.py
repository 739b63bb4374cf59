"""SampledPlant: one FMU read per state, never a stale one.

Its outputs must be the FMU's own at every state: checked against a second
FMU instance driven through the same inputs and steps (an independent read,
not the cache), across each way the state changes."""

from __future__ import annotations

import numpy as np

from plant_fmu.plant import Plant, SampledPlant

FIELDS = ("q", "qd", "motor_angle", "motor_speed", "current", "motor_torque", "tool_force")


def _same(a, b) -> None:
    assert a.t == b.t
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.energy_total == b.energy_total and a.brake_engaged == b.brake_engaged


def test_one_read_per_state_and_a_fresh_one_after_every_change():
    with SampledPlant() as sampled, Plant() as plain:
        first = sampled.outputs()
        assert sampled.outputs() is first            # the same sample while nothing changed
        _same(first, plain.outputs())

        def both(fn):
            fn(sampled)
            fn(plain)
            _same(sampled.outputs(), plain.outputs())

        both(lambda p: p.set_inputs(servo_voltage=[2.0, -1.0, 0.5], servo_enable=True))
        both(lambda p: p.step(0.01))
        moved = sampled.outputs()
        assert moved is not first and moved.t == 0.01
        assert not np.array_equal(moved.motor_speed, first.motor_speed)   # it did move

        snap_s, snap_p = sampled.get_state(), plain.get_state()
        both(lambda p: p.step(0.02))
        sampled.set_state(snap_s)
        plain.set_state(snap_p)
        _same(sampled.outputs(), plain.outputs())    # back at 0.01 s, not the 0.03 s sample
        sampled.free_state(snap_s)
        plain.free_state(snap_p)

        # a compiled loop steps the FMU through its raw entry points, then says so
        held = sampled.outputs()
        sampled.raw_fmi2_advanced(sampled.time, True)
        assert sampled.outputs() is not held

        both(lambda p: p.reset(q_start=(0.1, -0.2, 0.3)))
        assert sampled.outputs().t == 0.0
        np.testing.assert_allclose(sampled.outputs().q, (0.1, -0.2, 0.3))
