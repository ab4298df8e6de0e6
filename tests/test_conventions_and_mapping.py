"""Frame conversions against closed forms, the mapping file's structure checks, and the
built-in mapping through the mapped plant equal, bit for bit, to the fast path."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from fmpy import read_model_description

from sqs_cosim.cosim.execution import InProcessController, run_execution
from sqs_cosim.cosim.fmu_plant import FmuPlant
from sqs_cosim.cosim.observers import TrackingRecorder
from sqs_cosim.cosim.timebase import Timebase
from sqs_cosim.errors import ConfigError
from sqs_cosim.experiment import load_experiment
from sqs_cosim.mapping import conventions as cv
from sqs_cosim.mapping.check import check_mapping
from sqs_cosim.mapping.mapped_plant import MappedPlant, start_values, thruster_input_values
from sqs_cosim.mapping.plant_mapping import builtin_mapping, mapping_from_dict
from sqs_cosim.run_setup import initial_state, make_controller, make_design, plant_start_values
from sqs_cosim.vehicle.kinematics import euler_to_quaternion, rotation_body_to_ned, unwrap_to

RNG = np.random.default_rng(7)
ANGLES = [np.array([RNG.uniform(-1, 1), RNG.uniform(-1.2, 1.2), RNG.uniform(-3, 3)]) for _ in range(20)]


def test_enu_ned_and_flu_frd_swap_axes_as_rep_103_says():
    np.testing.assert_array_equal(cv.world_vector_to_ned([1.0, 2.0, 3.0], "ENU"), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(cv.body_vector_to_frd([1.0, 2.0, 3.0], "FLU"), [1.0, -2.0, -3.0])
    np.testing.assert_array_equal(cv.world_vector_to_ned([1.0, 2.0, 3.0], "NED"), [1.0, 2.0, 3.0])
    # Each map is its own inverse.
    v = RNG.normal(size=3)
    np.testing.assert_array_equal(cv.world_vector_to_ned(cv.world_vector_to_ned(v, "ENU"), "ENU"), v)


@pytest.mark.parametrize("world, body", [("ENU", "FLU"), ("ENU", "FRD"), ("NED", "FLU"), ("NED", "FRD")])
def test_euler_and_quaternion_conversions_agree_with_the_rotation_matrices(world, body):
    P_w = cv.NED_FROM_ENU if world == "ENU" else np.eye(3)
    P_b = cv.FRD_FROM_FLU if body == "FLU" else np.eye(3)
    for angles in ANGLES:
        R_theirs = rotation_body_to_ned(*angles)  # the FMU's body in the FMU's world
        R_ours = P_w @ R_theirs @ P_b
        converted = cv.euler_to_ned_frd(angles, world, body)
        np.testing.assert_allclose(rotation_body_to_ned(*converted), R_ours, atol=1e-12)
        np.testing.assert_allclose(cv.euler_to_ned_frd(converted, world, body) % (2 * math.pi),
                                   angles % (2 * math.pi), atol=1e-9)  # its own inverse
        q = cv.quaternion_to_ned_frd(euler_to_quaternion(*angles), world, body)
        assert q[0] >= 0
        np.testing.assert_allclose(q, euler_to_quaternion(*cv.rotation_to_euler(R_ours)), atol=1e-12)


def test_enu_flu_euler_closed_form():
    """Roll stays, pitch flips sign, yaw is measured from north instead of east, clockwise."""
    np.testing.assert_allclose(cv.euler_to_ned_frd([0.1, 0.2, 0.3], "ENU", "FLU"), [0.1, -0.2, math.pi / 2 - 0.3])
    # Facing east in ENU (yaw 0) is heading 90 degrees in NED.
    np.testing.assert_allclose(cv.euler_to_ned_frd([0.0, 0.0, 0.0], "ENU", "FLU"), [0.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(cv.euler_rates_to_ned_frd([1.0, 2.0, 3.0], "ENU", "FLU"), [1.0, -2.0, -3.0])


def test_velocity_frames_and_euler_rates():
    for angles in ANGLES[:5]:
        eta = np.concatenate([np.zeros(3), angles])
        v_body = RNG.normal(size=3)
        v_world = cv.body_velocity_to_world(eta, v_body)
        np.testing.assert_allclose(v_world, rotation_body_to_ned(*angles) @ v_body, atol=1e-15)
        np.testing.assert_allclose(cv.world_velocity_to_body(eta, v_world), v_body, atol=1e-14)
        omega = RNG.normal(size=3)
        np.testing.assert_allclose(cv.euler_rates_to_body_rates(eta, cv.body_rates_to_euler_rates(eta, omega)),
                                   omega, atol=1e-12)
    assert unwrap_to(-3.1, 3.1) == pytest.approx(-3.1 + 2 * math.pi)
    assert unwrap_to(0.5, 0.4) == 0.5


def test_thruster_conversions_follow_the_thrust_curve():
    vehicle = load_experiment().vehicle()
    commands = np.array([1.0, -1.0, 0.5, -0.5, 2.0, 0.0, 0.25, -0.25])
    base = {"variables": [f"t{k}" for k in range(1, 9)]}
    thrust = mapping_from_dict({"inputs": {"thrusters": {**base, "quantity": "thrust_n"}}}, "m").thrusters
    np.testing.assert_allclose(thruster_input_values(thrust, vehicle, commands)[:2], [40.0, -40.0], rtol=1e-3)
    assert thruster_input_values(thrust, vehicle, commands)[4] == thruster_input_values(thrust, vehicle, commands)[0]
    rpm = mapping_from_dict({"inputs": {"thrusters": {**base, "quantity": "propeller_speed_rad_s",
                                                      "scale": 60 / (2 * math.pi)}}}, "m").thrusters
    np.testing.assert_allclose(thruster_input_values(rpm, vehicle, commands)[2],
                               0.5 * vehicle.omega_max_rad_s * 60 / (2 * math.pi))
    six = mapping_from_dict({"inputs": {"thrusters": {"variables": ["a", "b"], "slots": [3, 7]}}}, "m").thrusters
    np.testing.assert_array_equal(thruster_input_values(six, vehicle, commands), [0.5, 0.25])


@pytest.mark.parametrize("data, message", [
    ({"plant": {"world_frame": "NWU"}}, "'plant.world_frame' must be one of NED, ENU, got 'NWU'"),
    ({"plant": {"colour": 1}}, "unknown key 'plant.colour'"),
    ({"inputs": {"thrusters": {"variables": ["a"], "quantity": "volts"}}}, "'inputs.thrusters.quantity' must be one of"),
    ({"inputs": {"thrusters": {"variables": ["a", "b"], "slots": [1, 1]}}}, "'inputs.thrusters.slots' must give a distinct"),
    ({"outputs": {"position": ["a", "b"]}}, "'outputs.position' must name 3 variables, got 2"),
    ({"outputs": {"angular_velocity_frame": "inertial"}}, "'outputs.angular_velocity_frame' must be one of body, world, euler_rates"),
    ({"parameters": {"k": "stiff"}}, "'parameters.k' must be a finite number or a boolean"),
    ({"sensors": {}}, "unknown key 'sensors'"),
    ({"plant": {"model_exchange_step_s": 1e-12}}, "'plant.model_exchange_step_s' must be at least 1e-05 s, got 1e-12"),
])
def test_bad_mapping_files_name_the_key(data, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        mapping_from_dict(data, "bad.toml")


def test_start_values_carry_the_initial_state_into_the_fmu_convention():
    mapping = mapping_from_dict({
        "plant": {"world_frame": "ENU", "body_frame": "FLU"},
        "start": {"position": ["e", "n", "u"], "euler": ["r", "p", "y"], "linear_velocity": ["vf", "vl", "vu"],
                  "angular_velocity": ["wf", "wl", "wu"]}}, "m")
    values = start_values(mapping, [1.0, 2.0, 3.0, 0.1, 0.2, 0.3], [0.4, 0.5, 0.6, 0.7, 0.8, 0.9])
    assert values == pytest.approx({"e": 2.0, "n": 1.0, "u": -3.0, "r": 0.1, "p": -0.2, "y": math.pi / 2 - 0.3,
                                    "vf": 0.4, "vl": -0.5, "vu": -0.6, "wf": 0.7, "wl": -0.8, "wu": -0.9})


def test_the_built_in_mapping_through_the_mapped_plant_equals_the_fast_path(plant_fmus, tmp_path):
    """Our FMU through MappedPlant with the identity mapping: byte-identical result.csv."""
    experiment = load_experiment().with_changes(duration_s=2.0, initial_error=np.array([0.2, 0.1, -0.1, 0.05, 0.0, 0.1]))
    design = make_design(experiment)
    eta0, nu0 = initial_state(experiment)
    vehicle = experiment.vehicle()
    values = plant_start_values(vehicle, experiment.controller.layout, eta0, nu0)
    parameters = {k: v for k, v in values.items() if not k.endswith("0")}
    mapping = dataclasses.replace(builtin_mapping(), builtin=False, parameters=parameters)
    timebase = Timebase.from_seconds(experiment.plant_step_s, experiment.controller.dt_s)
    steps = timebase.steps_for(experiment.duration_s)
    for name, plant in (("fast", FmuPlant(plant_fmus[2], values)),
                        ("mapped", MappedPlant(plant_fmus[2], mapping, vehicle, eta0, nu0))):
        recorder = TrackingRecorder(tmp_path / f"{name}.csv", experiment.trajectory())
        with plant:
            assert run_execution(plant, InProcessController(make_controller(experiment, design)), timebase, steps,
                                 [recorder]).complete
    assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "mapped.csv").read_bytes()


def test_the_documented_mapping_example_is_a_valid_complete_mapping():
    import re
    import tomllib
    from pathlib import Path

    page = Path(__file__).resolve().parent.parent / "docs" / "swapping-fmus.md"
    text = page.read_text(encoding="utf-8")
    section = text[text.index("## The mapping file"):]
    example = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    mapping = mapping_from_dict(tomllib.loads(example), "docs/swapping-fmus.md")
    assert mapping.missing_roles() == []
    assert mapping.world_frame == "ENU" and mapping.thrusters.slots == (1, 2, 3, 4, 5, 6)
    assert mapping.scaling["outputs.position"].unit == "m" and mapping.thrusters.unit == "N"


def test_split_step_matches_the_c_plants_substeps():
    from sqs_cosim.fmu.me_slave import split_step

    assert split_step(0.01, 1e-3) == (10, 0.0)  # 0.01 / 0.001 is 9.999...: float noise absorbed
    n, rest = split_step(0.0125, 1e-3)
    assert n == 12 and abs(rest - 0.0005) < 1e-15
    assert split_step(0.0005, 1e-3) == (0, 0.0005)


@pytest.mark.parametrize("change, problem", [
    (lambda m: dataclasses.replace(m, thrusters=dataclasses.replace(m.thrusters, variables=("thruster_cmd_1",) * 8)),
     "inputs.thrusters (thruster 2): 'thruster_cmd_1' already serves inputs.thrusters (thruster 1); "
     "an FMU input serves one role"),
    (lambda m: dataclasses.replace(m, current=("thruster_cmd_6", "current_e", "current_d")),
     "inputs.current[1]: 'thruster_cmd_6' already serves inputs.thrusters (thruster 6); an FMU input serves one role"),
    (lambda m: dataclasses.replace(m, outputs=m.outputs | {"position": ("x", "x", "x")}),
     "outputs.position[2]: 'x' already serves outputs.position[1]; an FMU output serves one role"),
    (lambda m: dataclasses.replace(m, start=m.start | {"euler": ("phi0", "phi0", "psi0")}),
     "start.euler[2]: 'phi0' already serves start.euler[1]; an FMU start value serves one role"),
])
def test_one_fmu_variable_serves_one_role(plant_fmus, change, problem):
    """Issue #27: thruster_cmd_1 for all eight thrusters passed the check and ran 'complete'
    with a 97 mm error. Each shared variable is one problem line."""
    md = read_model_description(str(plant_fmus[2]))
    mapping = dataclasses.replace(builtin_mapping(), builtin=False)
    assert check_mapping(md, mapping) == []
    problems = check_mapping(md, change(mapping))
    assert problem in problems
    assert all("already serves" in p for p in problems)



def test_a_parameter_outside_the_fmus_declared_range_is_a_problem(plant_fmus):
    """Issue #27: [parameters] internal_step = 1e-12 passed the check, then the run never
    returned. Our FMU declares internal_step's minimum; any FMU's declared min/max is held."""
    md = read_model_description(str(plant_fmus[2]))
    step = next(v for v in md.modelVariables if v.name == "internal_step")
    assert float(step.min) == 1e-5
    for value, wanted in ((1e-12, ["parameters: 'internal_step' = 1e-12 is outside the FMU's declared range "
                                   "1e-05 .. inf"]), (1e-5, []), (2e-3, [])):
        mapping = dataclasses.replace(builtin_mapping(), builtin=False, parameters={"internal_step": value})
        assert check_mapping(md, mapping) == wanted


@pytest.mark.parametrize("version", [2, 3])
def test_our_fmu_refuses_an_internal_step_below_its_minimum(plant_fmus, version):
    from sqs_cosim.errors import FmuError
    from sqs_cosim.fmu.slave import FmuSlave

    with FmuSlave(plant_fmus[version]) as slave:
        with pytest.raises(FmuError, match=r"parameter internal_step = 1e-12 s is below its minimum 1e-05 s"):
            slave.initialize(start_values={"internal_step": 1e-12})


def test_the_model_exchange_integrator_refuses_a_step_below_its_floor(tmp_path):
    from sqs_cosim.errors import FmuError
    from sqs_cosim.fmu.me_slave import MeSlave

    with pytest.raises(FmuError, match=r"^model-exchange integrator step must be at least 1e-05 s, got 1e-09$"):
        MeSlave(tmp_path / "any.fmu", step_s=1e-9)


def test_a_thruster_input_declared_as_a_command_is_not_a_thrust(plant_fmus):
    """Issue #27: the thruster unit was not checked as documented: our FMU's commands ("1")
    passed as thrusts in N. A thruster input's "1" is a unit; only a missing one is unknown."""
    md = read_model_description(str(plant_fmus[2]))
    base = dataclasses.replace(builtin_mapping(), builtin=False)
    as_thrust = dataclasses.replace(base, thrusters=dataclasses.replace(base.thrusters, quantity="thrust_n"))
    problems = check_mapping(md, as_thrust)
    assert len(problems) == 8
    assert problems[0] == ("inputs.thrusters (thruster 1): the FMU declares 'thruster_cmd_1' in 1, the role needs N (if it is in N "
                           "all the same, say so: inputs.thrusters.unit = \"1\")")
    stated = dataclasses.replace(as_thrust, thrusters=dataclasses.replace(as_thrust.thrusters, unit="1"))
    assert check_mapping(md, stated) == []
    assert check_mapping(md, base) == []  # commands into commands


def test_a_unit_message_says_who_stated_which_unit(plant_fmus):
    """Issue #23: the message read "'F' is in N, the role needs lbf" when the mapping asked for lbf."""
    md = read_model_description(str(plant_fmus[2]))
    base = dataclasses.replace(builtin_mapping(), builtin=False)
    stated = dataclasses.replace(base, thrusters=dataclasses.replace(base.thrusters, unit="lbf"))
    assert check_mapping(md, stated)[0] == ("inputs.thrusters (thruster 1): the FMU declares 'thruster_cmd_1' in 1, "
                                            "the mapping says lbf (inputs.thrusters.unit); they must agree: state 1, "
                                            "or leave inputs.thrusters.unit out to take the FMU's")
    wrong = dataclasses.replace(base, outputs=base.outputs | {"euler": ("phi", "theta", "u")})
    assert check_mapping(md, wrong)[0] == ("outputs.euler[3]: the FMU declares 'u' in m/s, the role needs rad, and m/s "
                                           "does not convert to rad; map a variable in rad or a unit that converts to it")


def test_scale_and_offset_may_be_given_per_thruster():
    """Issue #23: scale = [1, 1, 1, -1, -1, -1] was refused 'must be a finite number'; a thruster
    mounted reversed needed an SSP wrapper."""
    vehicle = load_experiment().vehicle()
    commands = np.array([0.5, -0.5, 0.25, 1.0, -1.0, 0.0, 0.75, -0.75])
    names = [f"t{k}" for k in range(1, 9)]
    signs = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0]
    mixed = mapping_from_dict({"inputs": {"thrusters": {"variables": names, "scale": signs,
                                                        "offset": [0.0] * 7 + [0.5]}}}, "m").thrusters
    np.testing.assert_array_equal(thruster_input_values(mixed, vehicle, commands),
                                  np.array(signs) * commands + np.array([0.0] * 7 + [0.5]))
    plain = mapping_from_dict({"inputs": {"thrusters": {"variables": names, "scale": [1] * 8}}}, "m").thrusters
    assert plain.scale == (1.0,) * 8 and plain.quantity_unit == "1"
    with pytest.raises(ConfigError, match=r"'inputs.thrusters.scale' must be one number or 8 \(one per thruster "
                                          r"variable\), got 3"):
        mapping_from_dict({"inputs": {"thrusters": {"variables": names, "scale": [1, -1, 1]}}}, "bad.toml")
    with pytest.raises(ConfigError, match=r"'inputs.thrusters.offset\[2\]' must be a finite number, got nan"):
        mapping_from_dict({"inputs": {"thrusters": {"variables": names, "offset": [0.0, math.nan] + [0.0] * 6}}},
                          "bad.toml")



def test_a_reversed_thruster_runs_through_a_per_thruster_sign(plant_fmus, tmp_path):
    """Our FMU rebuilt with thruster 4 mounted backwards (its command negated inside), driven
    through scale = -1 on that thruster alone, runs the helix bit for bit as the plain FMU."""
    from conftest import copy_c_sources

    from sqs_cosim.plant.build import build_plant_fmus, plant_source_dir
    from sqs_cosim.run_plan import PlantSource, RunOptions
    from sqs_cosim.tracking_run import InProcessMode, run_tracking

    src = copy_c_sources(plant_source_dir(), tmp_path / "src")
    model = src / "plant_model.c"
    line = "        double c = m->cmd[k], omega;\n"
    assert line in model.read_text()
    model.write_text(model.read_text().replace(line, line + "        if (k == 3) c = -c;  /* mounted backwards */\n"))
    reversed_fmu = build_plant_fmus(tmp_path / "build", source_dir=src)[2]
    experiment = load_experiment().with_changes(duration_s=2.0)
    quiet = RunOptions(plots=False, progress=False)
    mapping = dataclasses.replace(builtin_mapping(), builtin=False)
    signs = dataclasses.replace(mapping, thrusters=dataclasses.replace(
        mapping.thrusters, scale=(1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0, 1.0)))
    run_tracking(experiment, tmp_path / "plain", InProcessMode(), PlantSource.fmu(plant_fmus[2], mapping), quiet)
    run_tracking(experiment, tmp_path / "signed", InProcessMode(), PlantSource.fmu(reversed_fmu, signs), quiet)
    run_tracking(experiment, tmp_path / "unsigned", InProcessMode(), PlantSource.fmu(reversed_fmu, mapping), quiet)
    plain = (tmp_path / "plain" / "result.csv").read_text()
    assert (tmp_path / "signed" / "result.csv").read_text() == plain
    assert (tmp_path / "unsigned" / "result.csv").read_text() != plain  # without the sign it flies otherwise
