"""Our SSP reader takes the forms other tools write (issue #26): a component-only system (no
system connectors: what Ecos and libcosim accept) whose component inputs nothing connects,
driven through the mapping; components with outputs of types we do not read (Float32, Int32,
Boolean, an FMI 3 array), ignored unless mapped, and refused by the mapping check in one line
naming the type and dimensions when mapped."""

from __future__ import annotations

import re
import zipfile

import numpy as np
import pytest
from conftest import THIRD_PARTY_DIR

from sqs_cosim.experiment import load_experiment
from sqs_cosim.fmu.ssd import read_system
from sqs_cosim.mapping.check import check_mapping
from sqs_cosim.mapping.plant_mapping import load_mapping
from sqs_cosim.plant.build import ensure_plant_fmu
from sqs_cosim.plots import read_result
from sqs_cosim.run_plan import PlantSource, RunOptions
from sqs_cosim.tracking_run import InProcessMode, run_tracking

STATE = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="loop"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">
  <ssd:System name="loop">
    <ssd:Elements>
      <ssd:Component name="plant" source="resources/sqs_plant.fmu" type="application/x-fmu-sharedlibrary"/>
      <ssd:Component name="odd" source="resources/OddOutputs.fmu" type="application/x-fmu-sharedlibrary"/>
    </ssd:Elements>
  </ssd:System>
</ssd:SystemStructureDescription>
"""
MAPPING = """[plant]
name = "our plant FMU as the one component of a component-only SSP"

[inputs.thrusters]
variables = [{commands}]
quantity = "command"

[outputs]
position = ["plant.x", "plant.y", "plant.z"]
euler = ["plant.phi", "plant.theta", "plant.psi"]
linear_velocity = ["plant.u", "plant.v", "plant.w"]
angular_velocity = ["plant.p", "plant.q", "plant.r"]
thrust = [{thrusts}]

[start]
position = ["plant.x0", "plant.y0", "plant.z0"]
euler = ["plant.phi0", "plant.theta0", "plant.psi0"]
linear_velocity = ["plant.u0", "plant.v0", "plant.w0"]
angular_velocity = ["plant.p0", "plant.q0", "plant.r0"]
"""


@pytest.fixture(scope="module")
def odd_fmu(tmp_path_factory):
    """OddOutputs.fmu with its `single` output declared Float32 (never read by the master)."""
    from pythonfmu3.builder import FmuBuilder

    out = tmp_path_factory.mktemp("odd")
    built = FmuBuilder.build_FMU(THIRD_PARTY_DIR / "odd_outputs.py", dest=out)
    patched = out / "OddOutputs.fmu"
    with zipfile.ZipFile(built) as src:
        members = {info.filename: src.read(info) for info in src.infolist()}
    text = members["modelDescription.xml"].decode()
    members["modelDescription.xml"] = re.sub(r'<Float64 name="single"', '<Float32 name="single"', text).encode()
    patched.unlink()
    with zipfile.ZipFile(patched, "w", zipfile.ZIP_DEFLATED) as dst:
        for name, data in members.items():
            dst.writestr(name, data)
    return patched


@pytest.fixture(scope="module")
def loop_ssp(odd_fmu, tmp_path_factory):
    path = tmp_path_factory.mktemp("ssp") / "loop.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as package:
        package.writestr("SystemStructure.ssd", SSD)
        package.write(ensure_plant_fmu(2), "resources/sqs_plant.fmu")
        package.write(odd_fmu, "resources/OddOutputs.fmu")
    return path


def mapping(tmp_path, thrust_1="plant.thrust_1"):
    path = tmp_path / "loop.toml"
    commands = ", ".join(f'"plant.thruster_cmd_{k}"' for k in range(1, 9))
    thrusts = ", ".join([f'"{thrust_1}"'] + [f'"plant.thrust_{k}"' for k in range(2, 9)])
    path.write_text(MAPPING.format(commands=commands, thrusts=thrusts))
    return load_mapping(path)


def test_an_unconnected_component_input_is_an_input_of_the_system(loop_ssp):
    system = read_system(loop_ssp)
    try:
        variables = {v.name: v for v in system.model_description.modelVariables}
        assert variables["plant.thruster_cmd_1"].causality == "input"
        assert variables["odd.vector"].dimensions and variables["odd.single"].type == "Float32"
    finally:
        system.close()


def test_a_component_only_system_driven_through_the_mapping_is_our_plant(loop_ssp, tmp_path):
    """The odd component's Int32, Boolean, array and Float32 outputs are never read; the plant
    component, its inputs driven by the mapping, gives our FMU's run."""
    experiment = load_experiment().with_changes(duration_s=2.0, initial_error=np.array([0.1, -0.1, 0.05, 0, 0, 0.05]))
    options = RunOptions(plots=False, progress=False)
    ours = run_tracking(experiment, tmp_path / "ours", InProcessMode(), None, options)
    theirs = run_tracking(experiment, tmp_path / "ssp", InProcessMode(), PlantSource.ssp(loop_ssp, mapping(tmp_path)),
                          options)
    assert ours["complete"] and theirs["complete"], theirs["reason"]
    a, b = read_result(tmp_path / "ours" / "result.csv"), read_result(tmp_path / "ssp" / "result.csv")
    for name in STATE:
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("variable, problem", [
    ("odd.vector", "'odd.vector' is a Float64 array of dimensions [3]; a role takes a scalar float64 (Real), one "
                   "variable per value"),
    ("odd.single", "'odd.single' is Float32, not a float64 (Real)"),
    ("odd.count", "'odd.count' is Int32, not a float64 (Real)"),
])
def test_a_mapped_output_we_do_not_read_is_refused_in_one_line(variable, problem, loop_ssp, tmp_path):
    system = read_system(loop_ssp)
    try:
        problems = check_mapping(system.model_description, mapping(tmp_path, thrust_1=variable))
    finally:
        system.close()
    assert problems == [f"outputs.thrust[1]: {problem}"]
