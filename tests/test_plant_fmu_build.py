"""The plant FMUs as files: validation, layout, variables vs the table, exports, (re)builds."""

from __future__ import annotations

import datetime
import math
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import fmpy
import numpy as np
import pytest
from conftest import copy_c_sources
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from sqs_cosim import __version__, cbuild
from sqs_cosim.errors import FmuBuildError
from sqs_cosim.plant.build import (
    STAMP_NAME,
    binary_dirs,
    build_plant_fmus,
    default_build_dir,
    ensure_plant_fmu,
    plant_source_dir,
)
from sqs_cosim.plant.generate import generate_files
from sqs_cosim.plant.variables import plant_variables
from sqs_cosim.vehicle.vehicle_file import load_vehicle

VERSIONS = (2, 3)
HEADERS = Path(fmpy.__file__).parent / "c-code"
REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("version", VERSIONS)
def test_fmpy_validate_reports_no_problem(plant_fmus, version):
    assert validate_fmu(str(plant_fmus[version])) == []


@pytest.mark.processes  # fmutool (fmu-manipulation-toolbox), a third-party program
@pytest.mark.parametrize("version", VERSIONS)
def test_fmutool_check_reports_no_error(plant_fmus, version):
    # fmutool -check validates against the FMI XSD and runs semantic checks; every finding is
    # logged as ERROR and makes the exit code non-zero.
    fmutool = Path(sys.executable).parent / "fmutool"
    result = subprocess.run([str(fmutool), "-input", str(plant_fmus[version]), "-check"],
                            capture_output=True, text=True, timeout=120)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "ERROR" not in output, output
    assert f"seems to be compliant with FMI-{version}.0" in output, output
    assert f"No semantic error against the FMI-{version} standard" in output, output


@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_layout_binary_and_sources(plant_fmus, version):
    with zipfile.ZipFile(plant_fmus[version]) as fmu:
        names = set(fmu.namelist())
    assert "modelDescription.xml" in names
    assert f"binaries/{binary_dirs()[version]}/sqs_plant.so" in names
    expected_sources = {"plant_model.c", "plant_model.h", "plant_vars.c", "plant_vars.h", f"fmi{version}_plant.c"}
    assert expected_sources <= {n.removeprefix("sources/") for n in names if n.startswith("sources/")}
    # The directories fmpy looks in on this machine.
    assert binary_dirs()[version] == (fmpy.platform if version == 2 else fmpy.platform_tuple)


@pytest.mark.parametrize("version", VERSIONS)
def test_every_variable_matches_the_table(plant_fmus, version):
    md = read_model_description(str(plant_fmus[version]))
    by_name = {v.name: v for v in md.modelVariables}
    table = plant_variables(load_vehicle())
    assert set(by_name) == {v.name for v in table} | {"time"}
    assert by_name["time"].causality == "independent" and by_name["time"].valueReference == 0
    types = {"Real": "Real" if version == 2 else "Float64",
             "Integer": "Integer" if version == 2 else "Int32", "Boolean": "Boolean"}
    for row in table:
        var = by_name[row.name]
        assert var.valueReference == row.value_reference, row.name
        assert var.causality == row.causality, row.name
        assert var.type == types[row.var_type], row.name
        assert var.description == row.description, row.name
        if row.var_type == "Real":
            assert var.unit == row.unit, row.name
        if row.causality == "output":
            assert var.start is None and var.initial == "calculated", row.name
            assert var.variability == ("continuous" if row.var_type == "Real" else "discrete"), row.name
        elif row.causality == "parameter":
            assert var.variability == "fixed", row.name
        else:
            assert var.variability == "continuous", row.name
        if row.start is not None:
            if row.var_type == "Boolean":
                assert str(var.start).lower() == str(row.start).lower(), row.name
            else:
                assert float(var.start) == float(row.start), row.name  # exact round trip
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert {u.variable.name for u in md.outputs} == {v.name for v in outputs}
    assert {u.variable.name for u in md.initialUnknowns} == {v.name for v in outputs}
    assert md.coSimulation.modelIdentifier == "sqs_plant"
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.defaultExperiment.stopTime == "10" and md.defaultExperiment.stepSize == "0.01"


@pytest.mark.parametrize("version", VERSIONS)
def test_the_description_says_who_what_when_and_how_to_show_it(plant_fmus, version):
    md = read_model_description(str(plant_fmus[version]))
    assert md.author == "the sqs-cosim authors" and md.version == __version__
    assert md.copyright == "Copyright (c) 2026 the sqs-cosim authors"
    assert md.license.startswith("MIT")
    datetime.datetime.strptime(md.generationDateAndTime, "%Y-%m-%dT%H:%M:%SZ")  # xs:dateTime, UTC
    by_name = {v.name: v for v in md.modelVariables}
    for k in range(1, 9):  # the commands' range, as the model clamps them
        assert (float(by_name[f"thruster_cmd_{k}"].min), float(by_name[f"thruster_cmd_{k}"].max)) == (-1.0, 1.0)
    units = {u.name: u for u in md.unitDefinitions}
    for unit, shown in (("rad", "deg"), ("rad/s", "deg/s")):
        [display] = units[unit].displayUnits
        assert display.name == shown and display.factor == pytest.approx(180 / math.pi, rel=1e-15)
    for name in ("phi", "theta", "psi", "phi0", "psi0"):
        assert by_name[name].displayUnit == "deg", name
    assert by_name["r"].displayUnit == "deg/s" and by_name["x"].displayUnit is None
    if version == 3:
        assert float(md.coSimulation.fixedInternalStepSize) == 1e-3  # the internal_step parameter's default


@pytest.mark.parametrize("version", VERSIONS)
def test_archive_members_have_normal_permissions_and_the_license(plant_fmus, version):
    with zipfile.ZipFile(plant_fmus[version]) as fmu:
        modes = {item.filename: (item.external_attr >> 16) & 0o777 for item in fmu.infolist()}
        license_text = fmu.read("documentation/licenses/license.txt").decode()
    binary = f"binaries/{binary_dirs()[version]}/sqs_plant.so"
    assert modes.pop(binary) == 0o755
    assert set(modes.values()) == {0o644}, modes
    assert license_text == (REPO / "LICENSE").read_text()
    assert "Copyright (c) 2026 the sqs-cosim authors" in license_text and license_text.startswith("MIT License")


@pytest.mark.parametrize("version", VERSIONS)
def test_the_fmu_ships_its_reference_result_as_the_reference_fmus_do(plant_fmus, version, tmp_path):
    """FMI-LS-REF: extra/org.fmi-standard.fmi-ls-ref/ holds the manifest and the result it names:
    every output over the default experiment, which fmpy reads and reproduces."""
    from fmpy import simulate_fmu
    from fmpy.util import read_csv

    ref = "extra/org.fmi-standard.fmi-ls-ref"
    with zipfile.ZipFile(plant_fmus[version]) as fmu:
        manifest = ElementTree.fromstring(fmu.read(f"{ref}/fmi-ls-manifest.xml"))
        ns = "{http://fmi-standard.org/fmi-ls-manifest}"
        assert manifest.tag == "fmiReferences"
        assert manifest.get(f"{ns}fmi-ls-name") == "org.fmi-standard.fmi-ls-ref"
        assert manifest.get(f"{ns}fmi-ls-version")
        [related] = manifest.findall("Related")
        assert (related.get("type"), related.get("role")) == ("text/csv", "result")
        (tmp_path / "ref.csv").write_bytes(fmu.read(f"{ref}/{related.get('source')}"))
    reference = read_csv(str(tmp_path / "ref.csv"))
    md = read_model_description(str(plant_fmus[version]))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert list(reference.dtype.names) == ["time"] + outputs
    assert reference["time"][0] == 0.0 and reference["time"][-1] == 10.0 and reference.size == 1001
    assert reference["z"][-1] < -0.1  # buoyant (B > W), it rises
    again = simulate_fmu(str(plant_fmus[version]), output=outputs, output_interval=0.01)  # the default experiment's step
    np.testing.assert_allclose(again["time"], reference["time"], atol=1e-12)
    for name in outputs:
        np.testing.assert_allclose(again[name], reference[name], rtol=0, atol=1e-12, err_msg=name)


@pytest.mark.slow  # builds both FMUs twice
def test_source_date_epoch_makes_the_build_reproducible(tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1767225600")  # 2026-01-01T00:00:00Z
    first = build_plant_fmus(tmp_path / "a", force=True)
    second = build_plant_fmus(tmp_path / "b", force=True)
    for version in VERSIONS:
        assert first[version].read_bytes() == second[version].read_bytes()
        assert read_model_description(str(first[version])).generationDateAndTime == "2026-01-01T00:00:00Z"


def _header_function_names(version: int) -> set[str]:
    text = (HEADERS / f"fmi{version}Functions.h").read_text()
    names = set(re.findall(rf"FMI{version}_Export\s+(fmi{version}\w+)TYPE\s+(fmi{version}\w+)\s*;", text))
    assert names and all(a == b for a, b in names)
    return {a for a, _ in names}


@pytest.mark.parametrize("version", VERSIONS)
def test_library_exports_exactly_the_fmi_functions(plant_fmus, version, tmp_path):
    with zipfile.ZipFile(plant_fmus[version]) as fmu:
        so = Path(fmu.extract(f"binaries/{binary_dirs()[version]}/sqs_plant.so", tmp_path))
    result = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True)
    exported = {line.split()[-1] for line in result.stdout.splitlines() if line.split()[1] in "TtWDBR"}
    expected = _header_function_names(version)
    assert len(expected) == (44 if version == 2 else 75)
    assert expected <= exported, sorted(expected - exported)
    # -fvisibility=hidden: nothing but the FMI API (no plant_* helpers) leaks out.
    assert {name for name in exported if not name.startswith("_")} == expected


def test_default_dirs_point_into_the_checkout():
    assert plant_source_dir() == REPO / "fmus" / "plant"
    assert default_build_dir() == REPO / "fmus" / "build"


def test_guid_is_deterministic_and_follows_the_sources(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(plant_source_dir(), src)
    first = generate_files(src)
    assert generate_files(src) == first
    guid = re.search(r'PLANT_GUID "(\{[0-9a-f-]{36}\})"', first["plant_vars.h"]).group(1)
    assert f'guid="{guid}"' in first["modelDescription_fmi2.xml"]
    assert f'instantiationToken="{guid}"' in first["modelDescription_fmi3.xml"]
    with open(src / "plant_model.c", "a") as handle:
        handle.write("/* changed */\n")
    assert guid not in generate_files(src)["plant_vars.h"]


@pytest.mark.slow  # compiles both FMUs several times
def test_rebuild_only_when_something_changed(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(plant_source_dir(), src)
    out = tmp_path / "build"
    paths = build_plant_fmus(out, source_dir=src)
    assert set(paths) == {2, 3} and all(p.is_file() for p in paths.values())
    stamp = (out / STAMP_NAME).read_text()
    mtimes = {v: p.stat().st_mtime_ns for v, p in paths.items()}

    # Nothing changed: no rebuild.
    assert ensure_plant_fmu(2, out, source_dir=src) == paths[2]
    assert ensure_plant_fmu(3, out, source_dir=src) == paths[3]
    assert {v: p.stat().st_mtime_ns for v, p in paths.items()} == mtimes
    assert (out / STAMP_NAME).read_text() == stamp

    # A source changed: both FMUs are rebuilt with a new GUID.
    old_guid = read_model_description(str(paths[2])).guid
    with open(src / "plant_model.c", "a") as handle:
        handle.write("/* a change */\n")
    ensure_plant_fmu(2, out, source_dir=src)
    assert (out / STAMP_NAME).read_text() != stamp
    assert all(p.stat().st_mtime_ns != mtimes[v] for v, p in paths.items())
    assert read_model_description(str(paths[2])).guid != old_guid
    assert read_model_description(str(paths[3])).guid != old_guid
    assert not list(out.glob(".building-*"))

    # A missing FMU is rebuilt too.
    paths[3].unlink()
    assert ensure_plant_fmu(3, out, source_dir=src).is_file()


def test_compile_error_raises_and_leaves_no_half_fmu(tmp_path):
    src = copy_c_sources(plant_source_dir(), tmp_path / "src", "plant_model.c", "this is not C;\n")
    out = tmp_path / "build"
    with pytest.raises(FmuBuildError) as info:
        build_plant_fmus(out, source_dir=src)
    first_line = str(info.value).splitlines()[0]
    assert first_line.startswith("gcc failed to compile the FMI 2 plant FMU:") and "error" in first_line
    assert not any(out.glob("*.fmu")) and not list(out.glob(".building-*"))
    assert not (out / STAMP_NAME).exists()


def test_missing_gcc_is_an_actionable_error(tmp_path, monkeypatch):
    monkeypatch.setattr(cbuild.shutil, "which", lambda name: None)
    with pytest.raises(FmuBuildError, match="gcc not found on PATH"):
        build_plant_fmus(tmp_path / "build", force=True)
    assert not any((tmp_path / "build").glob("*.fmu"))


def test_ensure_rejects_unknown_version(tmp_path):
    with pytest.raises(FmuBuildError, match="fmi_version must be 2 or 3"):
        ensure_plant_fmu(1, tmp_path)
