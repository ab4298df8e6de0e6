"""Third-party plants as they come: a partial [start] (every role optional, `heading`), the
plant's state after initialization held to the experiment's initial state (an error naming
the role and both values, or `accept_plant_initial_state`), late outputs (a plant that
publishes only in doStep: the t = 0 sample takes the written start values, or the run is
refused), and `fmu check` agreeing with `run` (errors exit 1, validator findings warn)."""

from __future__ import annotations

import json
import math
import re
import subprocess
import zipfile

import numpy as np
import pytest
from conftest import THIRD_PARTY_DIR
from mavlink_tools import PYTHON, assert_same_trajectory

from sqs_cosim.cli import main
from sqs_cosim.errors import ConfigError
from sqs_cosim.experiment import default_experiment_path, load_experiment
from sqs_cosim.mapping.conventions import heading_to_ned
from sqs_cosim.mapping.mapped_plant import start_values
from sqs_cosim.mapping.plant_mapping import mapping_from_dict
from sqs_cosim.mapping.start import check_first_step, settle_initial_state
from sqs_cosim.plots import read_result
from sqs_cosim.run_plan import PlantSource, RunOptions
from sqs_cosim.run_setup import initial_state
from sqs_cosim.tracking_run import InProcessMode, run_tracking

QUIET = RunOptions(plots=False, progress=False)

LATE_MAPPING = THIRD_PARTY_DIR / "late_heading_plant.toml"
DURATION_S = 2.0
FULL_START = {"position": ["a", "b", "c"], "euler": ["d", "e", "f"], "linear_velocity": ["g", "h", "i"],
              "angular_velocity": ["j", "k", "l"]}
ETA0 = np.array([5.0, 1.0, 2.0, 0.02, -0.03, 1.2])
NU0 = np.array([0.25, 0.0, 0.05, 0.0, 0.0, 0.05])


def mapping(start: dict, **policy):
    return mapping_from_dict({"start": {**start, **policy}}, "m.toml")


def late_mapping(tmp_path, **changes):
    """The late plant's mapping file with [start] keys replaced (value None: removed)."""
    lines = LATE_MAPPING.read_text().splitlines()
    for key, value in changes.items():
        lines = [line for line in lines if not line.startswith(f"{key} =")]
        if value is not None:
            lines.insert(lines.index("[start]") + 1, f"{key} = {value}")
    path = tmp_path / "late.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def experiment():
    return load_experiment().with_changes(duration_s=DURATION_S)


# -- the mapping's [start] ------------------------------------------------------------------

def test_every_start_role_is_optional_and_heading_takes_one_variable():
    empty = mapping_from_dict({"inputs": {"thrusters": {"variables": ["t"]}},
                               "outputs": {"position": ["x", "y", "z"], "euler": ["a", "b", "c"],
                                           "linear_velocity": ["u", "v", "w"], "angular_velocity": ["p", "q", "r"]}},
                              "m.toml")
    assert empty.missing_roles() == [] and empty.start == {}
    assert empty.unmapped_start_roles() == ["start.position", "start.euler", "start.linear_velocity",
                                            "start.angular_velocity"]
    partial = mapping({"position": ["n", "e", "d"], "heading": "psi0"}, accept_plant_initial_state=True)
    assert partial.start["heading"] == ("psi0",) and partial.start_policy.accept_plant_initial_state
    assert partial.unmapped_start_roles() == ["start.euler (roll, pitch)", "start.linear_velocity",
                                              "start.angular_velocity"]
    # The heading is the yaw in the FMU's world frame: in ENU counted from east, counterclockwise.
    assert start_values(partial, ETA0, NU0) == {"n": 5.0, "e": 1.0, "d": 2.0, "psi0": 1.2}
    enu = mapping_from_dict({"plant": {"world_frame": "ENU"}, "start": {"heading": "yaw0"}}, "m.toml")
    assert start_values(enu, ETA0, NU0) == {"yaw0": pytest.approx(math.pi / 2 - 1.2)}
    assert heading_to_ned(heading_to_ned(0.3, "ENU"), "ENU") == pytest.approx(0.3)


@pytest.mark.parametrize("start, message", [
    ({"heading": ["psi0"]}, "'start.heading' must be one FMU variable name (a string)"),
    ({"heading": "psi0", "euler": ["a", "b", "c"]}, "'start.heading' and 'start.euler' both set the yaw"),
    ({"accept_plant_initial_state": "yes"}, "'start.accept_plant_initial_state' must be true or false"),
    ({"tolerance": 0.0}, "'start.tolerance' must be positive"),
    ({"late_outputs": "ignore"}, "'start.late_outputs' must be one of start_values, refuse"),
    ({"speed": ["a"]}, "unknown key 'start.speed'"),
])
def test_bad_start_tables_name_the_key(start, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        mapping_from_dict({"start": start}, "m.toml")


# -- the state after initialization against the experiment's --------------------------------

def test_a_plant_that_reports_the_written_state_starts_from_the_experiment():
    settled = settle_initial_state(mapping(FULL_START), ETA0, NU0, ETA0 + 1e-9, NU0, "P.fmu")
    assert settled.source == "experiment" and not settled.late_outputs and not settled.warnings
    np.testing.assert_array_equal(settled.eta, ETA0 + 1e-9)  # the plant's own values, untouched
    # A yaw one turn away is the same heading.
    turned = ETA0 + np.array([0, 0, 0, 0, 0, 2 * math.pi])
    assert settle_initial_state(mapping(FULL_START), ETA0, NU0, turned, NU0, "P.fmu").differences == ()


def test_an_unmapped_role_beyond_the_tolerance_is_an_error_naming_the_role_and_both_values():
    partial = mapping({"position": ["a", "b", "c"], "heading": "f"})
    level_at_rest = np.array([5.0, 1.0, 2.0, 0.0, 0.0, 1.2])
    with pytest.raises(ConfigError) as info:
        settle_initial_state(partial, ETA0, NU0, level_at_rest, np.zeros(6), "P.fmu")
    text = str(info.value)
    assert text.startswith("P.fmu starts away from the experiment's initial state (tolerance 1e-06): "
                           "start.euler (phi, unmapped): the plant reports 0 rad, the experiment starts at 0.02 rad")
    assert "(2 more)" in text  # phi, theta, u, w, r: the first three shown
    assert text.endswith("map start.angular_velocity and start.euler and start.linear_velocity in [start] of "
                         "mapping m.toml, or set [start] accept_plant_initial_state = true to start from the "
                         "plant's state")
    # Within a looser stated tolerance it starts from the experiment.
    loose = mapping({"position": ["a", "b", "c"], "heading": "f"}, tolerance=1.0)
    assert settle_initial_state(loose, ETA0, NU0, level_at_rest, np.zeros(6), "P.fmu").source == "experiment"


def test_accepting_the_plant_initial_state_warns_and_starts_from_what_it_reports():
    partial = mapping({"position": ["a", "b", "c"]}, accept_plant_initial_state=True)
    reported = np.array([5.0, 1.0, 2.0, 0.0, 0.0, 0.0])
    settled = settle_initial_state(partial, ETA0, NU0, reported, np.zeros(6), "P.fmu")
    assert settled.source == "plant"
    np.testing.assert_array_equal(settled.eta, reported)
    np.testing.assert_array_equal(settled.nu, np.zeros(6))
    assert [d.component for d in settled.differences] == ["phi", "theta", "psi", "u", "w", "r"]
    assert settled.differences[2].role == "start.heading"
    assert len(settled.warnings) == 1 and "the run starts from the plant's state" in settled.warnings[0]
    summary = settled.summary()
    assert summary["initial_state"] == "plant" and summary["experiment_eta0"] == ETA0.tolist()
    assert summary["differences"][3] == {"role": "start.linear_velocity", "component": "u", "unit": "m/s",
                                         "plant": 0.0, "experiment": 0.25, "mapped": False}


def test_late_outputs_take_the_written_start_values_or_are_refused():
    partial = mapping({"position": ["a", "b", "c"], "heading": "f"}, accept_plant_initial_state=True)
    stale = np.zeros(6)  # nothing published yet
    settled = settle_initial_state(partial, ETA0, NU0, stale, np.zeros(6), "P.fmu")
    assert [d.component for d in settled.late_outputs] == ["x", "y", "z", "psi"]
    np.testing.assert_array_equal(settled.eta, [5.0, 1.0, 2.0, 0.0, 0.0, 1.2])  # written; roll, pitch reported
    assert settled.warnings[0].startswith("P.fmu: its outputs after initialization do not reflect the start "
                                          "values written (start.position (x): written 5 m, the outputs read 0 m;")
    assert "the t = 0 sample takes the written start values" in settled.warnings[0]
    # After the first step the plant must report what was written, up to one step of motion ...
    assert check_first_step(settled, [5.01, 1.0, 2.0, 0.0, 0.0, 1.21], np.zeros(6), "P.fmu") is None
    # ... or it never took it.
    problem = check_first_step(settled, [0.01, 1.0, 2.0, 0.0, 0.0, 1.2], np.zeros(6), "P.fmu")
    assert problem.startswith("P.fmu does not take start.position (x): written 5 m, it reports 0 after "
                              "initialization and 0.01 after its first step")
    refusing = mapping({"position": ["a", "b", "c"]}, late_outputs="refuse")
    with pytest.raises(ConfigError, match='set \\[start\\] late_outputs = "start_values" in mapping m.toml'):
        settle_initial_state(refusing, ETA0, NU0, stale, np.zeros(6), "P.fmu")


# -- the plant that publishes only after its first step, closed loop ----------------------

def test_the_late_plant_runs_closed_loop_with_no_bogus_first_sample(third_party_fmus, tmp_path):
    fmu = third_party_fmus["late"]
    late = run_tracking(experiment(), tmp_path / "late", InProcessMode(), PlantSource.fmu(fmu, LATE_MAPPING), QUIET)
    control = late_mapping(tmp_path, publish_at_init=None)
    control.write_text(control.read_text() + "\n[parameters]\npublish_at_init = true\n")
    prompt = run_tracking(experiment(), tmp_path / "prompt", InProcessMode(), PlantSource.fmu(fmu, control), QUIET)
    assert late["complete"] and late["steps"] == 200 and prompt["complete"]
    # The late plant's run is the run of the same plant publishing at initialization, bit for bit.
    assert (tmp_path / "late" / "result.csv").read_bytes() == (tmp_path / "prompt" / "result.csv").read_bytes()
    assert late["plant_start"]["late_outputs"] is True and prompt["plant_start"]["late_outputs"] is False
    rows = read_result(tmp_path / "late" / "result.csv")
    eta0, _ = initial_state(experiment())
    # t = 0: where the start values put it, level and at rest (it accepts its own initial state).
    assert [rows[n][0] for n in ("x", "y", "z", "phi", "theta", "psi")] == [*eta0[:3], 0.0, 0.0, eta0[5]]
    assert [rows[n][0] for n in ("u", "v", "w", "p", "q", "r")] == [0.0] * 6
    assert late["plant_start"]["initial_state"] == "plant"
    assert {d["role"] for d in late["plant_start"]["differences"]} == {"start.linear_velocity",
                                                                         "start.angular_velocity"}
    assert late["max_position_error_m"] < 0.05  # not the 5 m of a vehicle seen at the origin
    assert len(late["warnings"]) == 2 and "publishes its outputs only after its first step" in late["warnings"][0]


def test_the_late_plant_is_refused_where_its_mapping_says_so(third_party_fmus, tmp_path):
    fmu = third_party_fmus["late"]
    with pytest.raises(ConfigError, match=r"starts away from the experiment's initial state .*"
                                          r"start.linear_velocity \(u, unmapped\): the plant reports 0 m/s, "
                                          r"the experiment starts at 0.25 m/s"):
        run_tracking(experiment(), tmp_path / "a", InProcessMode(),
                     PlantSource.fmu(fmu, late_mapping(tmp_path, accept_plant_initial_state=None)), QUIET)
    with pytest.raises(ConfigError, match="publishes its outputs only after its first step; set "
                                          r'\[start\] late_outputs = "start_values"'):
        run_tracking(experiment(), tmp_path / "b", InProcessMode(),
                     PlantSource.fmu(fmu, late_mapping(tmp_path, late_outputs='"refuse"')), QUIET)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()  # refused before any file


def test_a_start_value_the_plant_does_not_take_stops_the_run_after_its_first_step(third_party_fmus, tmp_path):
    swapped = late_mapping(tmp_path)
    swapped.write_text(swapped.read_text().replace('["start_north", "start_east", "start_down"]',
                                                   '["start_east", "start_north", "start_down"]'))
    summary = run_tracking(experiment(), tmp_path / "run", InProcessMode(),
                           PlantSource.fmu(third_party_fmus["late"], swapped), QUIET)
    assert summary["complete"] is False and summary["steps"] == 0
    assert summary["reason"].startswith("LateHeadingPlant.fmu does not take start.position (x): written 5 m, "
                                        "it reports 0 after initialization and ")
    assert summary["reason"].endswith("after its first step; check that the mapped variable is the start value "
                                      "of that output")


# -- fmu check agrees with run --------------------------------------------------------------

def test_fmu_check_passes_the_late_plant_with_warnings(third_party_fmus, capsys):
    fmu = third_party_fmus["late"]
    assert main(["fmu", "check", str(fmu), "--mapping", str(LATE_MAPPING)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"{fmu}: FMI 2.0, co-simulation; mapping {LATE_MAPPING}: 0 errors, 4 warnings"
    # pythonfmu writes no InitialUnknowns: the validator says so, a run does not mind.
    assert lines[1].startswith("  warning: FMI: ModelStructure/InitialUnknowns does not contain")
    # nor units: each mapped variable is taken in its role's unit
    assert lines[2].startswith("  warning: mapping: the FMU declares no unit for 16 mapped variables (north, ")
    assert lines[3].startswith("  warning: initialization (experiment helix): LateHeadingPlant.fmu: its outputs "
                               "after initialization do not reflect the start values written")
    assert "the run starts from the plant's state" in lines[4]


def test_fmu_check_fails_what_run_refuses(third_party_fmus, tmp_path, capsys):
    fmu = third_party_fmus["late"]
    strict = late_mapping(tmp_path, accept_plant_initial_state=None)
    assert main(["fmu", "check", str(fmu), "--mapping", str(strict)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith(": 1 error, 3 warnings")
    assert lines[1].startswith("  error: initialization (experiment helix): LateHeadingPlant.fmu starts away from "
                               "the experiment's initial state")
    assert main(["run", "--in-process", "--fmu", str(fmu), "--mapping", str(strict), "--duration", "1",
                 "--no-plots", "--out", str(tmp_path / "out")]) == 2
    assert "starts away from the experiment's initial state" in capsys.readouterr().err
    # With an experiment that starts (all but) at rest and level there is nothing to accept.
    rest = tmp_path / "rest.toml"
    rest.write_text(default_experiment_path().read_text().replace("omega_rad_s = 0.05", "omega_rad_s = 1e-9")
                    .replace("climb_m_s = 0.05", "climb_m_s = 0.0"))
    assert main(["fmu", "check", str(fmu), "--mapping", str(strict), "--config", str(rest)]) == 0
    assert capsys.readouterr().out.splitlines()[0].endswith(": 0 errors, 3 warnings")


@pytest.mark.parametrize("edit, finding", [
    (lambda t: t.replace('variableNamingConvention="flat"', 'variableNamingConvention="flat" colour="red"', 1),
     "attribute 'colour': The attribute 'colour' is not allowed"),   # the XML schema
    (lambda t: t.replace('<Real unit="m"/>', '<Real unit="m" start="1.0"/>', 1),
     'has initial="calculated" but provides a start value'),  # fmpy's reader
])
def test_what_fmpy_refuses_to_load_is_an_error_of_check_and_run_alike(plant_fmus, tmp_path, capsys, edit, finding):
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(plant_fmus[2]) as old, zipfile.ZipFile(broken, "w") as new:
        for item in old.infolist():
            data = old.read(item.filename)
            new.writestr(item, edit(data.decode()).encode() if item.filename == "modelDescription.xml" else data)
    assert main(["fmu", "check", str(broken)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith(": 1 error, 0 warnings") and lines[1].startswith("  error: FMI: ")
    assert finding in lines[1]
    assert main(["run", "--in-process", "--fmu", str(broken), "--duration", "1", "--no-plots",
                 "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert error.startswith("sqs-cosim: error: broken.fmu: invalid modelDescription.xml: ") and finding in error
    assert not (tmp_path / "out").exists()


# -- every mode ---------------------------------------------------------------------------

@pytest.mark.processes
def test_the_late_plant_runs_over_mavlink_as_in_process(third_party_fmus, tmp_path):
    args = ["--duration", str(DURATION_S), "--no-plots", "--fmu", str(third_party_fmus["late"]),
            "--mapping", str(LATE_MAPPING)]
    assert main(["run", "--in-process", "--out", str(tmp_path / "in"), *args]) == 0
    result = subprocess.run(PYTHON + ["run", "--out", str(tmp_path / "link"), *args], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stderr.count("sqs-cosim: warning: ") == 2  # the launcher reports the plant side's warnings
    assert_same_trajectory(tmp_path / "in" / "result.csv", tmp_path / "link" / "result.csv")
    in_process = json.loads((tmp_path / "in" / "summary.json").read_text())
    mavlink = json.loads((tmp_path / "link" / "summary.json").read_text())
    assert mavlink["complete"] and mavlink["plant_start"] == in_process["plant_start"]
    assert mavlink["warnings"] == in_process["warnings"]
    rows = read_result(tmp_path / "link" / "result.csv")
    assert rows["x"][0] == in_process["plant_start"]["eta0"][0] and rows["u"][0] == 0.0
