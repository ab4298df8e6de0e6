"""The plant FMUs through fmpy: state machine, errors, physics, stepping, FMU state, FMI 2 == FMI 3."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import scripted_inputs
from fmpy.fmi1 import FMICallException

from sqs_cosim.vehicle.dynamics import body_acceleration, state_derivative
from sqs_cosim.vehicle.kinematics import euler_to_quaternion
from sqs_cosim.vehicle.vehicle_file import load_vehicle

VERSIONS = (2, 3)
STATE = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")


def fn(version: int, name: str) -> str:
    return f"fmi{version}{name}"


# ----------------------------------------------------------------------------- state machine

@pytest.mark.parametrize("version", VERSIONS)
def test_do_step_before_initialization_is_an_error(open_plant, version):
    plant = open_plant(version)
    with pytest.raises(FMICallException):
        plant.step(0.01)
    assert f"{fn(version, 'DoStep')} called in state Instantiated" in plant.log_text()
    # The refused call did not break the instance: it still initializes and steps.
    plant.t = 0.0
    plant.init()
    plant.step(0.01)


@pytest.mark.parametrize("version", VERSIONS)
def test_fixed_parameter_only_before_exit_initialization(open_plant, version):
    plant = open_plant(version)
    plant.set(mass=12.0)                      # Instantiated: allowed
    plant.enter_init()
    plant.set(buoyancy=115.0)                 # Initialization Mode: allowed
    plant.fmu.exitInitializationMode()
    assert plant.get("mass", "buoyancy") == [12.0, 115.0]
    with pytest.raises(FMICallException):
        plant.set(mass=13.0)
    assert "parameter mass is fixed" in plant.log_text()
    with pytest.raises(FMICallException):
        plant.set(thruster_installed_1=False)
    assert plant.get("mass") == [12.0]
    plant.set(thruster_cmd_1=0.5, current_n=0.1)  # inputs stay settable while stepping
    with pytest.raises(FMICallException):
        plant.set(x=1.0)                           # outputs never
    assert "x is an output and cannot be set" in plant.log_text()


@pytest.mark.parametrize("version", VERSIONS)
def test_terminate_reset_and_rerun(open_plant, version):
    plant = open_plant(version)
    plant.init(x0=1.0)
    for k in range(20):
        plant.set(**scripted_inputs(k))
        plant.step(0.01)
    first = plant.outputs()
    plant.fmu.terminate()
    with pytest.raises(FMICallException):
        plant.step(0.01)
    assert f"{fn(version, 'DoStep')} called in state Terminated" in plant.log_text()
    with pytest.raises(FMICallException):
        plant.fmu.exitInitializationMode()
    plant.fmu.reset()
    # After reset every value is back at its start: x0 must be set again.
    plant.t = 0.0
    plant.init(x0=1.0)
    for k in range(20):
        plant.set(**scripted_inputs(k))
        plant.step(0.01)
    assert plant.outputs() == first


@pytest.mark.parametrize("version", VERSIONS)
def test_guid_mismatch_is_refused(open_plant, version):
    plant = open_plant(version, guid="{00000000-0000-0000-0000-000000000000}", instantiate=False)
    with pytest.raises(Exception, match="[Ff]ailed to instantiate"):
        plant.instantiate()
    word = "GUID" if version == 2 else "instantiationToken"
    assert f"{word} mismatch" in plant.log_text()
    assert "{00000000-0000-0000-0000-000000000000}" in plant.log_text()


@pytest.mark.parametrize("version", VERSIONS)
def test_outputs_in_initialization_mode_follow_the_initial_state(open_plant, version):
    plant = open_plant(version)
    plant.enter_init(start=2.5)
    plant.set(x0=3.0, psi0=0.4, u0=0.2)
    x, psi, u, qw, qz, t = plant.get("x", "psi", "u", "q_w", "q_z", "time")
    assert (x, psi, u, t) == (3.0, 0.4, 0.2, 2.5)
    assert qw == pytest.approx(math.cos(0.2)) and qz == pytest.approx(math.sin(0.2))
    plant.fmu.exitInitializationMode()
    plant.step(0.01)
    assert plant.get("time") == [pytest.approx(2.51, abs=1e-12)]


@pytest.mark.parametrize("version", VERSIONS)
def test_debug_logging_categories_are_honoured(open_plant, version):
    plant = open_plant(version)
    assert "instance 'plant' created" in plant.log_text()  # loggingOn=True at instantiation
    plant.messages.clear()
    plant.fmu.setDebugLogging(False, [])
    with pytest.raises(FMICallException):
        plant.step(0.01)
    assert plant.messages == []                       # everything off
    plant.fmu.setDebugLogging(True, ["logStatusError"])
    with pytest.raises(FMICallException):
        plant.step(0.01)
    assert [m[1] for m in plant.messages] == ["logStatusError"]
    plant.enter_init()
    assert len(plant.messages) == 1                   # logEvents still off
    plant.fmu.setDebugLogging(True, ["logEvents"])
    plant.fmu.exitInitializationMode()
    assert plant.messages[-1][1] == "logEvents"
    with pytest.raises(FMICallException):
        plant.fmu.setDebugLogging(True, ["logNoSuchThing"])


def test_unsupported_functions_log_and_return_error(open_plant):
    plant2 = open_plant(2).init()
    with pytest.raises(FMICallException):
        plant2.fmu.getDirectionalDerivative([plant2.variables["x"].valueReference],
                                            [plant2.variables["thruster_cmd_1"].valueReference], [1.0])
    assert "fmi2GetDirectionalDerivative is not supported" in plant2.log_text()
    plant3 = open_plant(3).init()
    with pytest.raises(FMICallException):
        plant3.fmu.updateDiscreteStates()
    assert "fmi3UpdateDiscreteStates is not supported" in plant3.log_text()
    with pytest.raises(FMICallException):
        plant3.fmu.enterEventMode()


# ----------------------------------------------------------------------------- failures

@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name, value, text", [
    ("thruster_cmd_3", math.nan, "input thruster_cmd_3 is NaN"),
    ("current_e", math.inf, "input current_e is +inf"),
])
def test_non_finite_input_fails_the_step(open_plant, version, name, value, text):
    plant = open_plant(version).init()
    plant.step(0.01)
    before = plant.get(*STATE)
    plant.set(**{name: value})
    with pytest.raises(FMICallException):
        plant.step(0.01)
    assert text in plant.log_text()
    assert plant.get(*STATE) == before  # refused before integrating
    with pytest.raises(FMICallException):
        plant.step(0.01, t=0.01)        # the instance is now in the error state
    assert "called in state Error" in plant.log_text()


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("params, text", [
    ({"mass": -1.0}, "parameter mass = -1 must be > 0"),
    ({"internal_step": 0.0}, "parameter internal_step = 0 must be > 0"),
    ({"internal_step": math.inf}, "parameter internal_step is infinite"),
    ({"I_y": math.nan}, "parameter I_y is NaN"),
    ({"weight": 0.0}, "parameter weight = 0 must be > 0"),
    ({"omega_max": -400.0}, "parameter omega_max = -400 must be > 0"),
    ({"c_th": 0.0}, "parameter c_th = 0 must be > 0"),
    ({"N_r": 0.5}, "parameter N_r = 0.5 would add energy"),
    ({"Z_ww": 1.0}, "parameter Z_ww = 1 would add energy"),
    ({"X_udot": 100.0}, "mass matrix M = M_RB + M_A is not positive definite"),
])
def test_invalid_parameter_fails_exit_initialization(open_plant, version, params, text):
    plant = open_plant(version)
    with pytest.raises(FMICallException) as info:
        plant.init(**params)
    assert info.value.function == fn(version, "ExitInitializationMode")
    assert text in plant.log_text()


@pytest.mark.parametrize("version", VERSIONS)
def test_initial_pitch_at_the_singularity_is_refused(open_plant, version):
    plant = open_plant(version)
    with pytest.raises(FMICallException):
        plant.init(theta0=math.pi / 2 - 1e-4)
    assert "theta0" in plant.log_text()
    assert "within 0.1 deg of +-90 deg (Euler singularity)" in plant.log_text()


@pytest.mark.parametrize("version", VERSIONS)
def test_pitching_into_the_singularity_stops_the_step(open_plant, version):
    plant = open_plant(version).init(theta0=math.pi / 2 - 0.003, q0=1.0)  # 0.17 deg away, 57 deg/s
    with pytest.raises(FMICallException):
        plant.step(0.01)
    assert "pitch theta=" in plant.log_text()
    assert "(Euler singularity)" in plant.log_text()


@pytest.mark.parametrize("version", VERSIONS)
def test_wrong_communication_point_is_refused(open_plant, version):
    plant = open_plant(version).init()
    for _ in range(8):
        plant.step(0.0125)
    assert plant.get("time") == [pytest.approx(0.1, abs=1e-12)]
    with pytest.raises(FMICallException):
        plant.step(0.0125, t=0.2)
    assert "differs from the FMU time" in plant.log_text()


# ----------------------------------------------------------------------------- thrusters

@pytest.mark.parametrize("version", VERSIONS)
def test_commands_are_clamped_and_counted(open_plant, version):
    params = load_vehicle()
    over = open_plant(version).init()
    full = open_plant(version).init()
    script = [1.7] * 3 + [0.5] * 2 + [-2.0]
    for cmd in script:
        over.set(thruster_cmd_1=cmd, thruster_cmd_6=-cmd)
        full.set(thruster_cmd_1=max(-1.0, min(1.0, cmd)), thruster_cmd_6=-max(-1.0, min(1.0, cmd)))
        over.step(0.01)
        full.step(0.01)
        assert over.get("thrust_1", "thrust_6") == full.get("thrust_1", "thrust_6")
        assert over.get(*STATE) == full.get(*STATE)
    assert over.get("thrust_1") == [pytest.approx(-params.max_thrust_n)]
    over.set(thruster_cmd_1=1.7)
    over.step(0.01)
    assert over.get("thrust_1") == [pytest.approx(params.max_thrust_n)] == [pytest.approx(40.0)]
    assert over.get("clamped_steps") == [5]   # 3 x 1.7, 1 x -2.0, 1 x 1.7
    assert full.get("clamped_steps") == [0]


@pytest.mark.parametrize("version", VERSIONS)
def test_uninstalled_thruster_gives_no_thrust(open_plant, version):
    removed = open_plant(version).init(thruster_installed_2=False)
    idle = open_plant(version).init()
    assert removed.get("thruster_installed_2") == [False]
    for _ in range(10):
        removed.set(thruster_cmd_1=0.3, thruster_cmd_2=5.0)  # out of range but not fitted
        idle.set(thruster_cmd_1=0.3, thruster_cmd_2=0.0)
        removed.step(0.01)
        idle.step(0.01)
    assert removed.get("thrust_2") == [0.0]
    assert removed.get(*STATE) == idle.get(*STATE)
    assert removed.get("clamped_steps") == [0]  # an uninstalled thruster's command is ignored


# ----------------------------------------------------------------------------- stepping

def _run(plant, steps: list[float]) -> list:
    for k, dt in enumerate(steps):
        plant.set(**scripted_inputs(k // 2))
        plant.step(dt)
    return plant.get(*STATE)


@pytest.mark.parametrize("version", VERSIONS)
def test_a_step_that_is_not_a_multiple_of_h_is_one_exact_shorter_substep(open_plant, version):
    # With h = 20 ms, a 12.5 ms step is a single partial RK4 substep of exactly 12.5 ms:
    # identical to h = 12.5 ms, where the same step is one full RK4 step.
    partial = open_plant(version).init(internal_step=0.02, u0=0.5, r0=0.3)
    exact = open_plant(version).init(internal_step=0.0125, u0=0.5, r0=0.3)
    steps = [0.0125] * 40
    assert _run(partial, steps) == _run(exact, steps)
    assert partial.get("time") == [pytest.approx(0.5, abs=1e-12)]
    assert exact.get("time") == [pytest.approx(0.5, abs=1e-12)]

    # 12.5 h = 12 full steps + one half step: identical to a 12 h step followed by a 0.5 h step
    # (inputs held over both). h = 2^-10 s so that every step and remainder is exact in binary.
    h = 2.0**-10
    one = open_plant(version).init(internal_step=h, u0=0.5, r0=0.3)
    split = open_plant(version).init(internal_step=h, u0=0.5, r0=0.3)
    for k in range(20):
        one.set(**scripted_inputs(k))
        one.step(12.5 * h)
        split.set(**scripted_inputs(k))
        split.step(12 * h)
        split.step(0.5 * h)
    assert one.get(*STATE) == split.get(*STATE)
    assert one.get("time") == [250 * h]
    # ... and differs from simply ignoring the half-step remainder.
    short = open_plant(version).init(internal_step=h, u0=0.5, r0=0.3)
    for k in range(20):
        short.set(**scripted_inputs(k))
        short.step(12 * h)
    assert short.get(*STATE) != one.get(*STATE)


def _reference_run(params, state0, inputs, steps, h):
    """Python RK4 over dynamics.state_derivative with the FMU's substep rule."""
    state = np.array(state0, dtype=float)
    for k, dt in enumerate(steps):
        cmd = np.clip([inputs[k][f"thruster_cmd_{j}"] for j in range(1, 9)], -1.0, 1.0)
        omega = cmd * params.omega_max_rad_s
        thrust = params.c_th_n_s2 * omega * np.abs(omega)
        tau = params.configuration @ thrust
        current = np.array([inputs[k]["current_n"], inputs[k]["current_e"], inputs[k]["current_d"]])
        n_full = math.floor(dt / h + 1e-9)
        rest = dt - n_full * h
        substeps = [h] * n_full + ([rest] if rest > 1e-9 * h else [])
        for sub in substeps:
            f = lambda s: state_derivative(params, s, tau, current)  # noqa: E731
            k1 = f(state)
            k2 = f(state + 0.5 * sub * k1)
            k3 = f(state + 0.5 * sub * k2)
            k4 = f(state + sub * k3)
            state = state + sub / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    nu_dot = body_acceleration(params, state[:6], state[6:], tau, current)
    return state, nu_dot, thrust


def test_fmu_implements_the_python_reference_model(open_plant):
    params = load_vehicle()
    state0 = [0.5, -0.2, 1.0, 0.1, -0.2, 0.3, 0.3, -0.1, 0.05, 0.02, -0.03, 0.1]
    plant = open_plant(2).init(**{f"{name}0": value for name, value in zip(STATE, state0)})
    steps = [0.0125] * 40  # 12 full 1 ms steps + one 0.5 ms substep each
    inputs = [scripted_inputs(k) for k in range(len(steps))]
    for k, dt in enumerate(steps):
        plant.set(**inputs[k])
        plant.step(dt)
    state, nu_dot, thrust = _reference_run(params, state0, inputs, steps, 1e-3)
    np.testing.assert_allclose(plant.get(*STATE), state, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(plant.get("u_dot", "v_dot", "w_dot", "p_dot", "q_dot", "r_dot"), nu_dot,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(plant.get(*[f"thrust_{k}" for k in range(1, 9)]), thrust, rtol=1e-14)
    np.testing.assert_allclose(plant.get("q_w", "q_x", "q_y", "q_z"),
                               euler_to_quaternion(*state[3:6]), rtol=1e-9, atol=1e-12)
    assert plant.get("q_w")[0] >= 0.0


# ----------------------------------------------------------------------------- FMU state

@pytest.mark.parametrize("version", VERSIONS)
def test_get_set_and_serialized_fmu_state_rewind_exactly(open_plant, version):
    plant = open_plant(version).init(u0=0.4)
    for k in range(5):
        plant.set(**scripted_inputs(k))
        plant.step(0.0125)
    saved_t = plant.t
    state = plant.fmu.getFMUState()
    blob = plant.fmu.serializeFMUState(state)

    def continue_run(driver):
        driver.t = saved_t
        trajectory = []
        for k in range(5, 25):
            driver.set(**scripted_inputs(k))
            driver.step(0.0125)
            trajectory.append(driver.outputs())
        return trajectory

    first = continue_run(plant)
    plant.fmu.setFMUState(state)
    assert continue_run(plant) == first                 # bit-identical re-run
    restored = plant.fmu.deserializeFMUState(blob)
    plant.fmu.setFMUState(restored)
    assert continue_run(plant) == first
    # A fresh instance can adopt the serialized state too.
    other = open_plant(version).init()
    other_state = other.fmu.deserializeFMUState(blob)
    other.fmu.setFMUState(other_state)
    assert continue_run(other) == first
    with pytest.raises(FMICallException):
        plant.fmu.deserializeFMUState(b"\0" * 16)
    for s in (state, restored):
        plant.fmu.freeFMUState(s)
    other.fmu.freeFMUState(other_state)


def test_fmi2_and_fmi3_trajectories_are_bit_identical(open_plant):
    plants = {v: open_plant(v).init(z0=1.0, phi0=0.1, r0=0.2, internal_step=0.002) for v in VERSIONS}
    for k in range(150):
        dt = 0.01 if k % 3 else 0.013
        rows = {}
        for version, plant in plants.items():
            plant.set(**scripted_inputs(k))
            if version == 3:
                event, terminate, early, last = plant.step(dt)
                assert (event, terminate, early) == (False, False, False)
                assert last == pytest.approx(plant.t, abs=1e-12)
            else:
                plant.step(dt)
            rows[version] = plant.outputs()
        assert rows[2] == rows[3], k
    assert rows[2][0] == pytest.approx(150 * 0.01 + 50 * 0.003, abs=1e-12)
