"""A second FMI importer: libcosim (the Open Simulation Platform's
co-simulation engine, through libcosimpy) loads the FMU, checks it, and
steps it to the same result as fmpy."""

from __future__ import annotations

import numpy as np
from fmpy import simulate_fmu


def test_libcosim_runs_the_fmu_as_fmpy_does(fmu_file):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_step_size(step_size=1_000_000)          # 1 ms, in ns
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(fmu_file),
                                                         instance_name="v15"))
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer=observer)
    manipulator = CosimManipulator.create_override()
    ex.add_manipulator(manipulator=manipulator)
    variables = {v.name.decode(): v for v in ex.slave_variables(slave_index=idx)}
    assert variables["servo_enable"].type == CosimVariableType.BOOLEAN.value
    vr = {name: v.reference for name, v in variables.items()}
    volts = {"servo_voltage[1]": 1.0, "servo_voltage[2]": -0.4, "servo_voltage[3]": 0.6}
    manipulator.slave_boolean_values(idx, [vr["servo_enable"]], [True])
    manipulator.slave_real_values(idx, [vr[k] for k in volts], list(volts.values()))
    assert ex.simulate_until(target_time=500_000_000)               # 0.5 s
    q_cosim = observer.last_real_values(idx, [vr[f"q[{k}]"] for k in (1, 2, 3)])

    start = dict(volts, servo_enable=True)
    r = simulate_fmu(str(fmu_file), fmi_type="CoSimulation", stop_time=0.5, step_size=0.001,
                     output_interval=0.001, start_values=start, output=["q[1]", "q[2]", "q[3]"])
    q_fmpy = [r[f"q[{k}]"][-1] for k in (1, 2, 3)]
    assert abs(q_fmpy[0] - r["q[1]"][0]) > 0.01                     # the arm moved
    assert np.allclose(q_cosim, q_fmpy, atol=1e-9), (q_cosim, q_fmpy)
