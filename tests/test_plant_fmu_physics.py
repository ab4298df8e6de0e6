"""The plant FMUs against the Python model and against closed forms of the physics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sqs_cosim.errors import FmuError
from sqs_cosim.fmu.slave import FmuSlave
from sqs_cosim.vehicle import dynamics, thrusters
from sqs_cosim.vehicle.kinematics import STATE_NAMES
from sqs_cosim.vehicle.vehicle_file import load_vehicle

P = load_vehicle()
COMMANDS = [f"thruster_cmd_{k}" for k in range(1, 9)]
CURRENT = ["current_n", "current_e", "current_d"]
STEP_S = 0.01


def run_fmu(path, schedule, duration_s, start_values=None):
    """Step an FMU at 10 ms with piecewise-constant inputs; return times and the 12 states.

    `schedule` is a list of (t_from_s, commands[8], current_ned[3]) in time order.
    """
    with FmuSlave(path) as slave:
        slave.initialize(0.0, start_values)
        inputs = slave.real_block(COMMANDS + CURRENT)
        outputs = slave.real_block(STATE_NAMES)
        steps = round(duration_s / STEP_S)
        times = np.arange(steps + 1) * STEP_S
        states = np.empty((steps + 1, 12))
        states[0] = slave.read(outputs)
        segment = -1
        for k in range(steps):
            t = k * STEP_S
            while segment + 1 < len(schedule) and schedule[segment + 1][0] <= t + 1e-12:
                segment += 1
                inputs.values[:8] = schedule[segment][1]
                inputs.values[8:] = schedule[segment][2]
                slave.write(inputs)
            slave.do_step(t, STEP_S)
            states[k + 1] = slave.read(outputs)
    return times, states


def scripted_schedule(duration_s: float, seed: int = 7):
    rng = np.random.default_rng(seed)
    schedule = []
    for i, t in enumerate(np.arange(0.0, duration_s, 2.0)):
        current = np.array([0.1, -0.05, 0.02]) if i >= 5 else np.zeros(3)
        schedule.append((float(t), rng.uniform(-0.35, 0.35, 8), current))
    return schedule


def reference_trajectory(schedule, duration_s, state0):
    """The Python model integrated by solve_ivp (rtol 1e-10) over each constant-input segment."""
    T = P.configuration  # all 8 thrusters installed
    times, states = [0.0], [state0]
    bounds = [s[0] for s in schedule] + [duration_s]
    state = np.asarray(state0, dtype=float)
    for (t0, cmd, current), t1 in zip(schedule, bounds[1:]):
        tau = T @ thrusters.thrust_from_command(P, cmd)
        t_eval = np.arange(round(t0 / STEP_S) + 1, round(t1 / STEP_S) + 1) * STEP_S
        sol = solve_ivp(
            lambda t, x: dynamics.state_derivative(P, x, tau, current),
            (t0, t1), state, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t_eval,
        )
        assert sol.success, sol.message
        times.extend(sol.t)
        states.extend(sol.y.T)
        state = sol.y[:, -1]
    return np.array(times), np.array(states)


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_matches_the_python_model_over_30_s(plant_fmus, version):
    schedule = scripted_schedule(30.0)
    times, fmu_states = run_fmu(plant_fmus[version], schedule, 30.0)
    ref_times, ref_states = reference_trajectory(schedule, 30.0, np.zeros(12))
    np.testing.assert_allclose(times, ref_times, rtol=0, atol=1e-9)
    # The script must really move every degree of freedom, or the comparison proves little.
    assert np.ptp(fmu_states[:, :3], axis=0).min() > 0.3
    assert np.ptp(fmu_states[:, 3:6], axis=0).min() > 0.05
    assert np.abs(fmu_states[:, 4]).max() < math.radians(60)
    np.testing.assert_allclose(fmu_states[:, :3], ref_states[:, :3], rtol=0, atol=1e-6)
    np.testing.assert_allclose(fmu_states[:, 3:6], ref_states[:, 3:6], rtol=0, atol=1e-6)
    np.testing.assert_allclose(fmu_states[:, 6:], ref_states[:, 6:], rtol=0, atol=1e-6)


def neutral_start_values():
    """W = B and r_g = r_b: no restoring force or moment anywhere."""
    return {"weight": P.buoyancy_n, "z_g": 0.0}


@pytest.mark.parametrize("version", [2, 3])
def test_neutral_vehicle_at_rest_stays_at_rest(plant_fmus, version):
    off = [(0.0, np.zeros(8), np.zeros(3))]
    start = {**neutral_start_values(), "z0": 3.0, "psi0": 0.7, "phi0": 0.2, "theta0": -0.3}
    _, states = run_fmu(plant_fmus[version], off, 5.0, start)
    expected = np.array([0, 0, 3.0, 0.2, -0.3, 0.7, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(states, np.tile(expected, (len(states), 1)))


@pytest.mark.parametrize("version", [2, 3])
def test_positively_buoyant_vehicle_rises_at_the_terminal_heave_speed(plant_fmus, version):
    _, states = run_fmu(plant_fmus[version], [(0.0, np.zeros(8), np.zeros(3))], 30.0)
    # (B - W) = Z_w w + Z_w|w| w |w| with the negative derivatives; w < 0 (rising in NED).
    Z_w, Z_ww = P.linear_damping[2], P.quadratic_damping[2]
    # For w < 0: -Z_ww w^2 + Z_w w - (B - W) = 0.
    a, b, c = -Z_ww, Z_w, -(P.buoyancy_n - P.weight_n)
    w_terminal = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert w_terminal == pytest.approx(-0.1728, abs=5e-4)
    assert states[-1, 8] == pytest.approx(w_terminal, rel=1e-6)
    # Level attitude and no horizontal motion: only heave.
    np.testing.assert_allclose(states[:, [0, 1, 3, 4, 5, 6, 7, 9, 10, 11]], 0.0, atol=1e-15)
    # It rises monotonically towards the terminal speed, never beyond it.
    assert np.all(np.diff(states[:, 8]) <= 0.0)
    assert states[:, 8].min() >= w_terminal - 1e-12


def random_motion_start(seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    nu0 = rng.uniform(-0.5, 0.5, 6)
    return {**{f"{n}0": float(v) for n, v in zip(STATE_NAMES[6:], nu0)}, "phi0": 0.3, "theta0": -0.2}


@pytest.mark.parametrize("version", [2, 3])
def test_kinetic_energy_never_rises_without_restoring_forces(plant_fmus, version):
    start = {**neutral_start_values(), **random_motion_start(3)}
    _, states = run_fmu(plant_fmus[version], [(0.0, np.zeros(8), np.zeros(3))], 20.0, start)
    energy = np.array([dynamics.kinetic_energy(P, s[6:]) for s in states])
    assert energy[0] > 0.1 and energy[-1] < 0.01 * energy[0]
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])


@pytest.mark.parametrize("version", [2, 3])
def test_mechanical_energy_never_rises_with_the_cg_offset(plant_fmus, version):
    start = {"weight": P.buoyancy_n, **random_motion_start(4)}  # W = B, CG 2 cm below CB
    _, states = run_fmu(plant_fmus[version], [(0.0, np.zeros(8), np.zeros(3))], 20.0, start)
    neutral = dataclasses.replace(P, weight_n=P.buoyancy_n)
    energy = np.array([dynamics.kinetic_energy(neutral, s[6:]) + dynamics.potential_energy(neutral, s[:6])
                       for s in states])
    assert energy[0] - energy[-1] > 0.05
    assert np.all(np.diff(energy) <= 1e-12 * abs(energy[0]))


def test_nan_input_raises_a_typed_error_naming_the_variable(plant_fmus):
    with FmuSlave(plant_fmus[2]) as slave:
        slave.initialize()
        inputs = slave.real_block(COMMANDS)
        inputs.values[2] = math.nan
        slave.write(inputs)
        with pytest.raises(FmuError, match="thruster_cmd_3") as info:
            slave.do_step(0.0, STEP_S)
        assert isinstance(info.value, RuntimeError)


def test_invalid_parameter_raises_a_typed_error_naming_it(plant_fmus):
    with FmuSlave(plant_fmus[3]) as slave:
        with pytest.raises(FmuError, match="mass"):
            slave.initialize(0.0, {"mass": -1.0})
