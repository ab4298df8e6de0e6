"""Systems of FMUs through SSP (`--ssp`): a thruster model (PythonFMU, FMI 2.0) feeding the
body forces into a hull model (pythonfmu3, FMI 3.0), built at test time and packed with
tests/third_party_fmus/auv_system.ssd, whose composition is our plant. Gauss-Seidel in the
order of the connections equals our single FMU to round-off (the thruster model has no
state); Jacobi lags the forces by one communication step, an O(h) coupling error, measured
here. The system runs closed loop in-process and over MAVLink, and `fmu check` checks it."""

from __future__ import annotations

import json
import shutil
import subprocess
import zipfile

import numpy as np
import pytest
from conftest import THIRD_PARTY_DIR
from mavlink_tools import PYTHON, assert_same_trajectory

from sqs_cosim.cli import main
from sqs_cosim.cosim.ssp_system import SspSystem
from sqs_cosim.errors import ConfigError
from sqs_cosim.experiment import load_experiment
from sqs_cosim.fmu.ssd import read_system
from sqs_cosim.mapping.plant_mapping import load_mapping
from sqs_cosim.plots import read_result
from sqs_cosim.run_plan import PlantSource, RunOptions
from sqs_cosim.tracking_run import InProcessMode, run_tracking

SSD = THIRD_PARTY_DIR / "auv_system.ssd"
MAPPING = THIRD_PARTY_DIR / "auv_system.toml"
DURATION_S = 2.0
INITIAL_ERROR = np.array([0.1, -0.1, 0.05, 0.02, -0.03, 0.05])
STATE = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
# The coupling error of Jacobi on this 2 s closed-loop run at h = 10 ms, the largest gap to our
# FMU (measured: 7.5e-4 m, 3.2e-4 rad, 2.6e-2 m/s; half that at h = 5 ms): below these bounds,
# far above round-off (Gauss-Seidel's 1e-17 m).
JACOBI_POSITION_BOUND_M = 1.5e-3
JACOBI_ATTITUDE_BOUND_RAD = 1e-3


@pytest.fixture(scope="module")
def system_fmus(tmp_path_factory):
    from pythonfmu.builder import FmuBuilder as Fmi2Builder
    from pythonfmu3.builder import FmuBuilder as Fmi3Builder

    out = tmp_path_factory.mktemp("ssp_fmus")
    return {
        "ThrusterModel.fmu": Fmi2Builder.build_FMU(THIRD_PARTY_DIR / "thruster_model.py", dest=out),
        "HullModel.fmu": Fmi3Builder.build_FMU(THIRD_PARTY_DIR / "hull_model.py", dest=out,
                                               project_files=[str(THIRD_PARTY_DIR / "vehicle_rk4.py")]),
    }


def pack(path, system_fmus, ssd_text: str | None = None):
    """An .ssp of the SSD (or `ssd_text`) and the two FMUs under resources/."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as package:
        package.writestr("SystemStructure.ssd", ssd_text if ssd_text is not None else SSD.read_text())
        for name, fmu in system_fmus.items():
            package.write(fmu, f"resources/{name}")
    return path


@pytest.fixture(scope="module")
def auv_ssp(system_fmus, tmp_path_factory):
    return pack(tmp_path_factory.mktemp("ssp") / "auv.ssp", system_fmus)


def mapping_with(tmp_path, scheme: str):
    path = tmp_path / f"{scheme}.toml"
    path.write_text(MAPPING.read_text().replace('ssp_scheme = "gauss-seidel"', f'ssp_scheme = "{scheme}"'))
    return path


def experiment(**changes):
    return load_experiment().with_changes(duration_s=DURATION_S, initial_error=INITIAL_ERROR, **changes)


def run(tmp_path, name, ssp_path=None, mapping=None, changes=None):
    """A closed-loop run in process on the SSP system (None: our FMU)."""
    plant = PlantSource.ssp(ssp_path, mapping) if ssp_path is not None else None
    summary = run_tracking(experiment(**(changes or {})), tmp_path / name, InProcessMode(), plant,
                           RunOptions(plots=False, progress=False))
    assert summary["complete"], summary["reason"]
    return summary, read_result(tmp_path / name / "result.csv")


def gaps(theirs, ours):
    position = np.sqrt(sum((theirs[n] - ours[n]) ** 2 for n in "xyz")).max()
    attitude = max(np.abs(theirs[n] - ours[n]).max() for n in ("phi", "theta", "psi"))
    return position, attitude


def test_the_system_reads_as_one_plant(auv_ssp):
    system = read_system(auv_ssp)
    try:
        assert [c.name for c in system.components] == ["thrusters", "hull"]
        assert system.order() == ["thrusters", "hull"]  # the forces flow from the thrusters to the hull
        variables = {v.name: v for v in system.model_description.modelVariables}
        assert variables["command_1"].causality == "input" and variables["north"].causality == "output"
        assert variables["start_north"].causality == "parameter"
        assert variables["north"].unit == "m"  # from the connector's FMU variable... or its own
        assert variables["hull.init_north"].causality == "parameter"  # component variables too
        assert variables["hull.force_x"].causality == "local"  # fed by a connection, not the mapping's
    finally:
        system.close()


def test_gauss_seidel_equals_our_single_fmu_and_jacobi_is_within_its_coupling_error(auv_ssp, tmp_path):
    _, ours = run(tmp_path, "ours")
    gs_summary, gs = run(tmp_path, "gs", ssp_path=auv_ssp, mapping=load_mapping(mapping_with(tmp_path, "gauss-seidel")))
    _, jacobi = run(tmp_path, "jacobi", ssp_path=auv_ssp, mapping=load_mapping(mapping_with(tmp_path, "jacobi")))
    assert gs_summary["ssp"]["scheme"] == "gauss-seidel" and gs_summary["ssp"]["order"] == ["thrusters", "hull"]
    assert gs_summary["fmu"] is None and gs_summary["plant_start"]["initial_state"] == "experiment"
    # Gauss-Seidel: the composition is our plant, to round-off.
    for name in STATE:
        np.testing.assert_allclose(gs[name], ours[name], rtol=0, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(gs["thrust_1"], ours["thrust_1"], atol=1e-9)
    # Jacobi: the forces one step late; the coupling error stays within its stated bound ...
    position, attitude = gaps(jacobi, ours)
    assert 1e-5 < position < JACOBI_POSITION_BOUND_M and 1e-5 < attitude < JACOBI_ATTITUDE_BOUND_RAD
    # ... and it is first order in h: half the step, half the error (a lag of one step per command).
    fine = {"plant_step_s": 0.005}
    _, ours_fine = run(tmp_path, "ours_fine", changes=fine)
    _, jacobi_fine = run(tmp_path, "jacobi_fine", ssp_path=auv_ssp,
                         mapping=load_mapping(mapping_with(tmp_path, "jacobi")), changes=fine)
    ratio = position / gaps(jacobi_fine, ours_fine)[0]
    assert 1.8 < ratio < 2.4, ratio  # measured 2.10


def test_a_bare_ssd_next_to_its_fmus_runs_as_the_package(system_fmus, auv_ssp, tmp_path):
    folder = tmp_path / "auv"
    (folder / "resources").mkdir(parents=True)
    shutil.copy(SSD, folder / "auv.ssd")
    for name, fmu in system_fmus.items():
        shutil.copy(fmu, folder / "resources" / name)
    mapping = load_mapping(MAPPING)
    experiment_ = experiment()
    from sqs_cosim.run_setup import make_plant

    with make_plant(experiment_, PlantSource.ssp(folder / "auv.ssd", mapping)) as bare, \
            make_plant(experiment_, PlantSource.ssp(auv_ssp, mapping)) as packed:
        for plant in (bare, packed):
            plant.set_commands(np.full(8, 0.4))
            for k in range(5):
                plant.step(k * 0.01, 0.01)
        np.testing.assert_array_equal(bare.eta, packed.eta)


def nested_ssd(flat: str) -> str:
    """The same system with the thruster model inside a subsystem 'propulsion': its commands
    in and its forces and thrusts out through the subsystem's connectors, the forces scaled by
    2 and offset by 3 N inside and undone outside (0.5 (2 F + 3) - 1.5 = F, exactly)."""
    start = flat.index('      <ssd:Component name="thrusters"')
    end = flat.index("</ssd:Component>", start) + len("</ssd:Component>")
    component = flat[start:end]
    forces = ("force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z")
    thrusts = tuple(f"thrust_{k}" for k in range(1, 9))
    commands = tuple(f"cmd_{k}" for k in range(1, 9))
    connectors = "".join(f'<ssd:Connector name="{n}" kind="input"><ssc:Real/></ssd:Connector>' for n in commands)
    connectors += "".join(f'<ssd:Connector name="{n}" kind="output"><ssc:Real/></ssd:Connector>' for n in forces + thrusts)
    scaled = '<ssc:LinearTransformation factor="{}" offset="{}"/>'
    inner = "".join(f'<ssd:Connection startConnector="{n}" endElement="thrusters" endConnector="{n}"/>' for n in commands)
    inner += "".join(f'<ssd:Connection startElement="thrusters" startConnector="{n}" endConnector="{n}">'
                     f'{scaled.format(2.0, 3.0)}</ssd:Connection>' for n in forces)
    inner += "".join(f'<ssd:Connection startElement="thrusters" startConnector="{n}" endConnector="{n}"/>' for n in thrusts)
    subsystem = (f'<ssd:System name="propulsion"><ssd:Connectors>{connectors}</ssd:Connectors>'
                 f"<ssd:Elements>{component}</ssd:Elements><ssd:Connections>{inner}</ssd:Connections></ssd:System>")
    outer = (flat[:start] + "SUBSYSTEM" + flat[end:]).replace('endElement="thrusters"', 'endElement="propulsion"')
    for n in forces:
        outer = outer.replace(f'<ssd:Connection startElement="thrusters" startConnector="{n}" endElement="hull" '
                              f'endConnector="{n}"/>',
                              f'<ssd:Connection startElement="propulsion" startConnector="{n}" endElement="hull" '
                              f'endConnector="{n}">{scaled.format(0.5, -1.5)}</ssd:Connection>')
    outer = outer.replace('startElement="thrusters"', 'startElement="propulsion"')
    return outer.replace("SUBSYSTEM", subsystem)


def test_a_nested_system_is_flattened_and_runs_as_the_flat_one(system_fmus, auv_ssp, tmp_path):
    text = nested_ssd(SSD.read_text())
    assert text.count("<ssd:System ") == 2 and 'startElement="thrusters"' in text  # only inside propulsion
    nested = pack(tmp_path / "nested.ssp", system_fmus, text)
    system = read_system(nested)
    try:
        assert [c.name for c in system.components] == ["hull", "propulsion.thrusters"]
        assert system.order() == ["propulsion.thrusters", "hull"]
        force = [c for c in system.connections if c.end == ("hull", "force_x")]
        assert [(c.start, c.factor, c.offset) for c in force] == [(("propulsion.thrusters", "force_x"), 1.0, 0.0)]
        assert system.split("propulsion.thrusters.cmd_1") == ("propulsion.thrusters", "cmd_1")
        assert "propulsion.thrusters.force_x" in {v.name for v in system.model_description.modelVariables}
    finally:
        system.close()
    mapping = load_mapping(MAPPING)
    _, flat = run(tmp_path, "flat", ssp_path=auv_ssp, mapping=mapping)
    summary, through = run(tmp_path, "nested", ssp_path=nested, mapping=mapping)
    assert summary["ssp"]["order"] == ["propulsion.thrusters", "hull"]
    assert (tmp_path / "nested" / "result.csv").read_bytes() == (tmp_path / "flat" / "result.csv").read_bytes()


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('<ssd:Connection startConnector="cmd_1" endElement="thrusters" endConnector="cmd_1"/>',
                         '<ssd:Connection startConnector="cmd_one" endElement="thrusters" endConnector="cmd_1"/>'),
     "connection propulsion.cmd_one -> propulsion.thrusters.cmd_1: nested system 'propulsion' has no connector 'cmd_one'"),
    (lambda t: t.replace('endElement="propulsion" endConnector="cmd_2"', 'endElement="propulsion" endConnector="cmd_1"'),
     "propulsion.cmd_1 is fed by two connections"),
    (lambda t: t.replace('</ssd:Connectors><ssd:Elements>',  # in the subsystem only (the outer ones are on lines)
                         '</ssd:Connectors><ssd:ParameterBindings><ssd:ParameterBinding>'
                         '<ssd:ParameterValues><ssv:ParameterSet version="1.0" name="p" '
                         'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"><ssv:Parameters>'
                         '<ssv:Parameter name="thrusters.x"><ssv:Real value="1"/></ssv:Parameter></ssv:Parameters>'
                         '</ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>'
                         '<ssd:Elements>'),
     "nested system 'propulsion': parameter bindings on a nested system are not supported"),
    (lambda t: t.replace('<ssd:Connection startElement="thrusters" startConnector="thrust_1" endConnector="thrust_1"/>',
                         '<ssd:Connection startConnector="cmd_1" endConnector="thrust_1"/>').replace(
        'startConnector="command_1" endElement="propulsion" endConnector="cmd_1"',
        'startElement="propulsion" startConnector="thrust_1" endElement="propulsion" endConnector="cmd_1"'),
     "goes round through nested systems' connectors back to itself"),  # issue #27: the message held NUL bytes
])
def test_a_broken_nested_system_is_one_line_naming_the_problem(system_fmus, tmp_path, edit, message):
    broken = pack(tmp_path / "broken.ssp", system_fmus, edit(nested_ssd(SSD.read_text())))
    with pytest.raises(ConfigError) as info:
        read_system(broken)
    assert message in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_fmu_check_checks_a_system(auv_ssp, tmp_path, capsys):
    assert main(["fmu", "check", str(auv_ssp), "--mapping", str(MAPPING)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == (f"{auv_ssp}: SSP system 'auv' of 2 FMUs, gauss-seidel in the order thrusters, hull; "
                        f"mapping {MAPPING}: 0 errors, 1 warning")
    assert lines[1].startswith("  warning: thrusters (resources/ThrusterModel.fmu): FMI: ModelStructure/InitialUnknowns")
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(MAPPING.read_text().replace('"north", "east"', '"nord", "east"'))
    assert main(["fmu", "check", str(auv_ssp), "--mapping", str(wrong)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("  error: mapping: outputs.position[1]: the FMU has no variable 'nord'; "
                               "candidates: north")
    # run refuses the same, in one line, before any file.
    assert main(["run", "--in-process", "--ssp", str(auv_ssp), "--mapping", str(wrong), "--duration", "1",
                 "--no-plots", "--out", str(tmp_path / "out")]) == 2
    assert "outputs.position[1]: the FMU has no variable 'nord'" in capsys.readouterr().err
    assert main(["run", "--in-process", "--ssp", str(auv_ssp), "--duration", "1", "--out", str(tmp_path / "o")]) == 2
    assert "--ssp needs --mapping" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not (tmp_path / "o").exists()


def test_a_mapping_template_of_a_system_names_its_connectors(auv_ssp, tmp_path, capsys):
    """`fmu mapping` of an SSP system: the roles of auv_system.toml, from the connectors alone
    (no component.variable name), nothing unsure; fmu check passes it as it is."""
    template = tmp_path / "auv.toml"
    assert main(["fmu", "mapping", str(auv_ssp), "--out", str(template)]) == 0
    capsys.readouterr()
    ours, hand = load_mapping(template), load_mapping(MAPPING)
    assert (ours.thrusters, ours.outputs, ours.thrust_outputs, ours.start) == \
        (hand.thrusters, hand.outputs, hand.thrust_outputs, hand.start)
    assert "# unsure" not in template.read_text()
    assert main(["fmu", "check", str(auv_ssp), "--mapping", str(template)]) == 0


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('endConnector="cmd_1"/>', 'endConnector="cmd_one"/>'),
     "connection command_1 -> thrusters.cmd_one: component 'thrusters' has no variable 'cmd_one'"),
    (lambda t: t.replace('<ssd:Connection startElement="hull" startConnector="north" endConnector="north"/>', ''),
     "system output 'north' is connected to nothing"),
    (lambda t: t.replace('startElement="thrusters" startConnector="force_y" endElement="hull" endConnector="force_y"',
                         'startElement="thrusters" startConnector="force_x" endElement="hull" endConnector="force_x"'),
     "hull.force_x is fed by two connections"),
    (lambda t: t.replace('startElement="hull" startConnector="north" endConnector="north"',
                         'startElement="hull" startConnector="init_north" endConnector="north"'),
     "connection hull.init_north -> north goes from a parameter to a output"),
    (lambda t: t.replace('kind="input"><ssc:Real/></ssd:Connector>', 'kind="inout"><ssc:Real/></ssd:Connector>', 1),
     "connector 'command_1' is of kind inout"),
    (lambda t: t.replace("<ssd:Elements>", "<ssd:Elemente>"), "invalid SSD"),
    (lambda t: t.replace('<ssd:Connection startConnector="command_1" endElement="thrusters" endConnector="cmd_1"/>',
                         '<ssd:Connection startConnector="command_1" endElement="thrusters" endConnector="cmd_1">'
                         '<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="2"/>'
                         '</ssc:IntegerMappingTransformation></ssd:Connection>'),
     "connection command_1 -> thrusters.cmd_1: the IntegerMappingTransformation is not supported"),
])
def test_a_broken_system_is_one_line_naming_the_problem(system_fmus, tmp_path, edit, message):
    broken = pack(tmp_path / "broken.ssp", system_fmus, edit(SSD.read_text()))
    with pytest.raises(ConfigError, match=None) as info:
        read_system(broken)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_the_system_steps_by_its_scheme(auv_ssp):
    """Gauss-Seidel hands the hull the forces of the commands just written; Jacobi those of
    the previous communication point (here: of the zero commands at initialization)."""
    def hull_after_one_step(scheme: str, command: float) -> np.ndarray:
        with SspSystem(auv_ssp, scheme=scheme) as system:
            system.initialize(0.0, {})
            commands = system.real_block([f"command_{k}" for k in range(1, 9)])
            commands.values[:] = command * np.linspace(-1.0, 1.4, 8)
            system.write(commands)
            system.do_step(0.0, 0.01)
            forces = [system.get_value(f"thrusters.{f}") for f in ("force_x", "force_y", "force_z")]
            assert any(forces) == (command != 0.0)  # the thrusters saw the commands in either scheme
            return np.array([system.get_value(f"hull.{n}") for n in ("surge", "sway", "heave", "p", "q", "r")])

    driven = hull_after_one_step("gauss-seidel", 0.5)
    free = hull_after_one_step("gauss-seidel", 0.0)
    assert np.abs(driven - free).max() > 1e-3
    np.testing.assert_array_equal(hull_after_one_step("jacobi", 0.5), free)


def test_a_linear_transformation_on_a_connection_is_applied(system_fmus, tmp_path):
    """<ssc:LinearTransformation> (where the schema puts it, and where fmpy's reader does not
    look): command_1 reaches the thruster model as 2 u + 0.1, at initialization and per step."""
    text = SSD.read_text().replace(
        '<ssd:Connection startConnector="command_1" endElement="thrusters" endConnector="cmd_1"/>',
        '<ssd:Connection startConnector="command_1" endElement="thrusters" endConnector="cmd_1">'
        '<ssc:LinearTransformation factor="2.0" offset="0.1"/></ssd:Connection>')
    scaled = pack(tmp_path / "scaled.ssp", system_fmus, text)
    with SspSystem(scaled) as system:
        (link,) = [c for c in system.system.connections if c.end == ("thrusters", "cmd_1")]
        assert (link.factor, link.offset) == (2.0, 0.1)
        system.initialize(0.0, {})
        assert system.get_value("thrusters.cmd_1") == 0.1  # 2 * 0 + 0.1
        commands = system.real_block([f"command_{k}" for k in range(1, 9)])
        commands.values[:] = 0.3
        system.write(commands)
        system.do_step(0.0, 0.01)
        assert system.get_value("thrusters.cmd_1") == 2.0 * 0.3 + 0.1
        assert system.get_value("thrusters.cmd_2") == 0.3
    broken = pack(tmp_path / "mapped.ssp", system_fmus, text.replace(
        '<ssc:LinearTransformation factor="2.0" offset="0.1"/>', '<ssc:LinearTransformation factor="two"/>'))
    with pytest.raises(ConfigError) as info:
        read_system(broken)
    assert "mapped.ssp: invalid SSD: " in str(info.value) and "'two' is not a valid value" in str(info.value)


@pytest.mark.processes
def test_the_system_runs_over_mavlink_as_in_process(auv_ssp, tmp_path):
    args = ["--duration", str(DURATION_S), "--no-plots", "--ssp", str(auv_ssp), "--mapping", str(MAPPING)]
    assert main(["run", "--in-process", "--out", str(tmp_path / "in"), *args]) == 0
    result = subprocess.run(PYTHON + ["run", "--out", str(tmp_path / "link"), *args], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert_same_trajectory(tmp_path / "in" / "result.csv", tmp_path / "link" / "result.csv")
    in_process = json.loads((tmp_path / "in" / "summary.json").read_text())
    mavlink = json.loads((tmp_path / "link" / "summary.json").read_text())
    assert mavlink["complete"] and mavlink["steps"] == 200
    assert mavlink["ssp"] == in_process["ssp"] and mavlink["ssp"]["file"] == str(auv_ssp)
    for key in ("rms_position_error_m", "max_position_error_m", "plant_start", "mapping"):
        assert mavlink[key] == in_process[key], key


@pytest.mark.parametrize("name", ["{outside}", "../../../{outside_name}"])
def test_a_component_name_is_a_label_never_a_path(system_fmus, tmp_path, name):
    """A component named like a folder elsewhere (issue #27: it wrote the archive's bytes
    there): the system reads, its FMU copied only into the reader's own folder."""
    outside = tmp_path / "outside"
    label = name.format(outside=outside, outside_name=outside.name)
    hostile = pack(tmp_path / "hostile.ssp", system_fmus, SSD.read_text().replace('"thrusters"', f'"{label}"'))
    system = read_system(hostile)
    try:
        assert [c.name for c in system.components] == [label, "hull"]
        work = system.components[0].fmu_path.parent.parent
        assert all(c.fmu_path.parent.parent == work for c in system.components)
        assert [c.fmu_path.name for c in system.components] == ["ThrusterModel.fmu", "HullModel.fmu"]
    finally:
        system.close()
    assert not outside.exists() and not any(tmp_path.parent.glob("outside*"))


def test_a_component_name_used_twice_is_refused(system_fmus, tmp_path):
    twice = pack(tmp_path / "twice.ssp", system_fmus, SSD.read_text().replace('"hull"', '"thrusters"'))
    with pytest.raises(ConfigError) as info:
        read_system(twice)
    assert str(info.value).endswith(": component name 'thrusters' is used twice; each component needs its own")
    assert str(info.value).startswith("twice.ssp: system ") and "\n" not in str(info.value)


def test_a_bare_ssd_source_outside_its_folder_is_refused(system_fmus, tmp_path):
    folder = tmp_path / "auv"
    folder.mkdir()
    for name, fmu in system_fmus.items():
        shutil.copy(fmu, tmp_path / name)  # beside the folder, not in it
    (folder / "auv.ssd").write_text(SSD.read_text().replace('source="resources/', 'source="../'))
    with pytest.raises(ConfigError, match=r"component 'thrusters': source '../ThrusterModel.fmu' leaves the folder "
                                          r"of auv.ssd; a bare .ssd's FMUs lie in its folder or below"):
        read_system(folder / "auv.ssd")


def test_a_parameter_file_the_package_lacks_is_named(system_fmus, tmp_path):
    """Issue #27: a missing .ssv was called "not an SSP package"."""
    text = SSD.read_text()
    binding = ('    </ssd:Connectors>\n    <ssd:ParameterBindings><ssd:ParameterBinding source="resources/tuning.ssv"/>'
               '</ssd:ParameterBindings>\n    <ssd:Elements>')
    assert text.count("    </ssd:Connectors>\n    <ssd:Elements>") == 1
    package = pack(tmp_path / "lacks.ssp", system_fmus, text.replace("    </ssd:Connectors>\n    <ssd:Elements>", binding))
    with pytest.raises(ConfigError) as refused:
        read_system(package)
    assert str(refused.value) == ("lacks.ssp: There is no item named 'resources/tuning.ssv' in the archive: the SSD "
                                  "refers to a file that is not in the package")


def test_systems_nested_too_deep_are_refused_before_they_are_read(tmp_path):
    """Issue #27: 120 nested systems were a traceback; the depth is checked on the XML first."""
    ns = 'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'
    depth = 40
    inner = "".join(f'<ssd:System name="s{k}"><ssd:Elements>' for k in range(depth)) + \
        "</ssd:Elements></ssd:System>" * depth
    (tmp_path / "deep.ssd").write_text(f'<?xml version="1.0"?>\n<ssd:SystemStructureDescription {ns} name="deep" '
                                       f'version="1.0">{inner}</ssd:SystemStructureDescription>\n')
    with pytest.raises(ConfigError, match=r"^deep.ssd: its systems nest more than 32 deep; flatten the SSD$"):
        read_system(tmp_path / "deep.ssd")


def test_an_ssd_that_is_not_xml_is_one_line(tmp_path):
    (tmp_path / "broken.ssd").write_text("<ssd:SystemStructureDescription")
    with pytest.raises(ConfigError, match=r"^broken.ssd: invalid SSD: "):
        read_system(tmp_path / "broken.ssd")
