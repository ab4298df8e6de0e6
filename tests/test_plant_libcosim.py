"""A second, independent master: DNV's libcosim (libcosimpy) steps the FMI 2.0 plant and must
reproduce the trajectory fmpy gives (libcosim crashes on FMI 3 FMUs, so FMI 2 only)."""

import numpy as np
from test_plant_fmu_physics import COMMANDS, STEP_S, run_fmu, scripted_schedule

from sqs_cosim.vehicle.kinematics import STATE_NAMES

STEP_NS = round(STEP_S * 1e9)


def run_libcosim(path, schedule, duration_s):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    execution = CosimExecution.from_step_size(step_size=STEP_NS)
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name="plant"))
    variables = {v.name.decode() if isinstance(v.name, bytes) else v.name: v.reference
                 for v in execution.slave_variables(index)}
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    override = CosimManipulator.create_override()
    execution.add_manipulator(override)
    command_vrs = [variables[n] for n in COMMANDS + ["current_n", "current_e", "current_d"]]
    state_vrs = [variables[n] for n in STATE_NAMES]

    steps = round(duration_s / STEP_S)
    states = np.empty((steps + 1, 12))
    segment = -1
    for k in range(steps):
        t = k * STEP_S
        while segment + 1 < len(schedule) and schedule[segment + 1][0] <= t + 1e-12:
            segment += 1
            values = list(schedule[segment][1]) + list(schedule[segment][2])
            assert override.slave_real_values(index, command_vrs, values)
        assert execution.step(1)
        states[k + 1] = observer.last_real_values(index, state_vrs)
    states[0] = 0.0
    return states


def test_libcosim_reproduces_the_fmpy_trajectory(plant_fmus):
    schedule = scripted_schedule(10.0)
    _, fmpy_states = run_fmu(plant_fmus[2], schedule, 10.0)
    cosim_states = run_libcosim(plant_fmus[2], schedule, 10.0)
    assert np.ptp(fmpy_states[:, 0]) > 0.05  # the run moves
    np.testing.assert_allclose(cosim_states, fmpy_states, rtol=1e-12, atol=1e-15)
