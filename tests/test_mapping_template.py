"""`sqs-cosim fmu mapping` (issue #23): a template from the FMU's variables, which passes
`fmu check` after the edits a user would make, listed per plant here, and runs as the
hand-written mapping does; and the worked example of docs/swapping-fmus.md, a plant in
degrees and newtons with thrusters mounted reversed, run through a mapping alone."""

from __future__ import annotations

import re
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sqs_cosim.cli import main
from sqs_cosim.experiment import load_experiment
from sqs_cosim.mapping.plant_mapping import load_mapping
from sqs_cosim.plots import read_result
from sqs_cosim.run_plan import PlantSource, RunOptions
from sqs_cosim.tracking_run import InProcessMode, run_tracking

HERE = Path(__file__).parent / "third_party_fmus"
QUIET = RunOptions(plots=False, progress=False)
STATE = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
INITIAL_ERROR = np.array([0.1, -0.1, 0.05, 0.02, -0.03, 0.05])


def experiment(duration_s=1.0, initial_error=INITIAL_ERROR):
    return load_experiment().with_changes(duration_s=duration_s, initial_error=np.asarray(initial_error, dtype=float))


def edited(text: str, edits: list[tuple[str, str]]) -> str:
    """The template after a user's edits: each replaces one line's text that occurs once."""
    for old, new in edits:
        assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times in the template"
        text = text.replace(old, new)
    return text


def template(fmu: Path, out: Path, capsys) -> str:
    assert main(["fmu", "mapping", str(fmu), "--out", str(out)]) == 0
    assert capsys.readouterr().out.startswith(f"{out}: mapping template for {fmu.name}, ")
    text = out.read_text()
    tomllib.loads(text)  # valid TOML as written, its unsure roles commented
    return text


def check_passes(fmu: Path, mapping: Path, capsys) -> list[str]:
    code = main(["fmu", "check", str(fmu), "--mapping", str(mapping)])
    lines = capsys.readouterr().out.splitlines()
    assert code == 0, lines
    return lines


# The edits a user makes to each test plant's template before `fmu check` passes. Every other
# role the template gets right by itself (names, causality, units, frames, the quantity).
USER_EDITS = {
    "enu": ("enu_flu_newton_plant.toml", []),
    "quaternion": ("ned_quaternion_rpm_plant.toml", []),
    "me": ("me_plant.toml", []),
    # It starts level and at rest: fmu check says to accept its own initial state.
    "late": ("late_heading_plant.toml", [("# accept_plant_initial_state = false", "accept_plant_initial_state = true")]),
}


@pytest.mark.parametrize("plant", sorted(USER_EDITS))
def test_a_template_after_a_users_edits_runs_as_the_hand_written_mapping(third_party_fmus, tmp_path, capsys, plant):
    mapping_file, edits = USER_EDITS[plant]
    fmu = third_party_fmus[plant]
    path = tmp_path / "template.toml"
    text = template(fmu, path, capsys)
    path.write_text(edited(text, edits))
    check_passes(fmu, path, capsys)
    initial = np.zeros(6) if plant in ("me", "late") else INITIAL_ERROR
    for name, mapping in (("template", load_mapping(path)), ("hand", load_mapping(HERE / mapping_file))):
        summary = run_tracking(experiment(initial_error=initial), tmp_path / name, InProcessMode(),
                               PlantSource.fmu(fmu, mapping), QUIET)
        assert summary["complete"]
    assert (tmp_path / "template" / "result.csv").read_bytes() == (tmp_path / "hand" / "result.csv").read_bytes()


def test_a_template_of_our_own_fmu_is_the_built_in_mapping(plant_fmus, tmp_path, capsys):
    from sqs_cosim.mapping.plant_mapping import builtin_mapping

    path = tmp_path / "ours.toml"
    template(plant_fmus[3], path, capsys)
    ours, built_in = load_mapping(path), builtin_mapping()
    assert (ours.thrusters.variables, ours.current, ours.outputs, ours.thrust_outputs, ours.start) == \
        (built_in.thrusters.variables, built_in.current, built_in.outputs, built_in.thrust_outputs, built_in.start)
    assert "# unsure" not in path.read_text()


def test_fmu_mapping_refuses_to_overwrite_a_file(plant_fmus, tmp_path, capsys):
    path = tmp_path / "mine.toml"
    path.write_text("# edited by hand\n")
    assert main(["fmu", "mapping", str(plant_fmus[2]), "--out", str(path)]) == 2
    assert capsys.readouterr().err == (f"sqs-cosim: error: --out {path} exists; give a new file name (a mapping is "
                                       "never overwritten)\n")
    assert path.read_text() == "# edited by hand\n"
    assert main(["fmu", "mapping", str(plant_fmus[2])]) == 0  # no --out: standard output
    assert capsys.readouterr().out.startswith("# Mapping template for sqs_plant_fmi2.fmu")


# -- the worked example: degrees, newtons, thrusters mounted reversed -------------------------

# What the user of docs/swapping-fmus.md does to the template of degree_newton_plant.fmu: pick
# yaw_deg over the compass heading (the one unsure role), and give thrusters 2, 5, 7 their sign.
DEGREE_EDITS = [
    ('# euler = ["roll_deg", "pitch_deg", "yaw_deg"]', 'euler = ["roll_deg", "pitch_deg", "yaw_deg"]'),
    ("# scale = [1, 1, 1, 1, 1, 1, 1, 1]", "scale = [1, -1, 1, 1, -1, 1, -1, 1]"),
]
# The same plant declaring no units: state them where `fmu check` says.
UNITLESS_EDITS = DEGREE_EDITS[1:] + [
    ('# euler = ["roll_deg", "pitch_deg", "yaw_deg"]',
     'euler = { variables = ["roll_deg", "pitch_deg", "yaw_deg"], unit = "deg" }'),
    ('angular_velocity = ["roll_rate", "pitch_rate", "yaw_rate"]',
     'angular_velocity = { variables = ["roll_rate", "pitch_rate", "yaw_rate"], unit = "deg/s" }'),
    ('euler = ["init_roll_deg", "init_pitch_deg", "init_yaw_deg"]',
     'euler = { variables = ["init_roll_deg", "init_pitch_deg", "init_yaw_deg"], unit = "deg" }'),
    ('angular_velocity = ["init_roll_rate", "init_pitch_rate", "init_yaw_rate"]',
     'angular_velocity = { variables = ["init_roll_rate", "init_pitch_rate", "init_yaw_rate"], unit = "deg/s" }'),
]


@pytest.fixture(scope="module")
def our_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ours") / "run"
    run_tracking(experiment(2.0), out, InProcessMode(), options=QUIET)
    return read_result(out / "result.csv")


@pytest.mark.parametrize("plant, edits", [("units", DEGREE_EDITS), ("unitless", UNITLESS_EDITS)])
def test_the_worked_example_runs_through_a_mapping_alone_as_our_plant(degree_fmus, our_run, tmp_path, capsys,
                                                                      plant, edits):
    """Template, the user's edits, fmu check, run: our FMU's closed loop. Both plants integrate
    our model under the same RK4 at 1 ms, so the runs differ only by the round-off of the
    degree conversions at the boundary (1e-16 relative per value, each way), which 2 s of
    closed loop leaves at 3e-17 m, 2e-16 rad, 8e-17 m/s (measured). 1e-12 keeps four orders of
    margin over that, while a wrong sign or unit is off by more than 1e-3 (the next test)."""
    fmu = degree_fmus[plant]
    path = tmp_path / "mapping.toml"
    text = template(fmu, path, capsys)
    # With no unit declared, the template points at the one its names give (roll_deg).
    assert text.count("no unit declared: taken in rad, but the names say deg: if so, state it") == \
        (2 if plant == "unitless" else 0)
    path.write_text(edited(text, edits))
    unitless = [line for line in check_passes(fmu, path, capsys) if "declares no unit" in line]
    if plant == "units":
        assert unitless == []
    else:  # what is in its role's unit (m, m/s, N) still has none, and may stay so
        listed = unitless[0].split("(")[1].split(")")[0].split(", ")
        assert "north" in listed and "motor_force_1" in listed
        assert not [name for name in listed if "deg" in name or "rate" in name]
    summary = run_tracking(experiment(2.0), tmp_path / "run", InProcessMode(), PlantSource.fmu(fmu, load_mapping(path)),
                           QUIET)
    assert summary["complete"] and summary["warnings"] == []
    theirs = read_result(tmp_path / "run" / "result.csv")
    for name in STATE + ("thrust_2", "thrust_5"):
        np.testing.assert_allclose(theirs[name], our_run[name], atol=1e-12, rtol=0, err_msg=name)


def test_without_the_signs_the_worked_example_flies_otherwise(degree_fmus, our_run, tmp_path, capsys):
    fmu = degree_fmus["units"]
    path = tmp_path / "mapping.toml"
    path.write_text(edited(template(fmu, path, capsys), DEGREE_EDITS[:1]))
    run_tracking(experiment(2.0), tmp_path / "run", InProcessMode(), PlantSource.fmu(fmu, load_mapping(path)), QUIET)
    theirs = read_result(tmp_path / "run" / "result.csv")
    assert max(np.abs(theirs[n] - our_run[n]).max() for n in "xyz") > 0.1  # 0.6 m in 2 s


def test_fmu_check_warns_of_a_plant_in_degrees_that_declares_no_units(degree_fmus, capsys):
    """Issue #23: such a plant passed fmu check with 0 errors and died 1.55 s into the run."""
    fmu = degree_fmus["unitless"]
    lines = check_passes(fmu, HERE / "degree_newton_plant.toml", capsys)
    assert lines[0].endswith(": 0 errors, 1 warning")
    assert lines[1] == (
        "  warning: mapping: the FMU declares no unit for 32 mapped variables (motor_force_1, motor_force_2, "
        "motor_force_3, motor_force_4, motor_force_5, motor_force_6, motor_force_7, motor_force_8, north, east, down, "
        "roll_deg, pitch_deg, yaw_deg, surge_speed, sway_speed, heave_speed, roll_rate, pitch_rate, yaw_rate, "
        "init_north, init_east, init_down, init_roll_deg, init_pitch_deg, init_yaw_deg, init_surge_speed, "
        "init_sway_speed, init_heave_speed, init_roll_rate, init_pitch_rate, init_yaw_rate): each is taken in its "
        "role's unit (m, rad, m/s, rad/s, N); for one that is not, state the unit of its values in the mapping, "
        "e.g. euler = { variables = [...], unit = \"deg\" }")
    # With its units declared, the same mapping checks clean.
    assert check_passes(degree_fmus["units"], HERE / "degree_newton_plant.toml", capsys)[0].endswith(
        ": 0 errors, 0 warnings")


def test_the_worked_example_of_the_docs_is_the_template_and_edits_tested_here(degree_fmus, tmp_path, capsys):
    """docs/swapping-fmus.md shows an excerpt of the template and the edits: held to the code."""
    page = (Path(__file__).resolve().parent.parent / "docs" / "swapping-fmus.md").read_text(encoding="utf-8")
    section = page[page.index("## Worked example"):page.index("## Systems of FMUs")]
    blocks = [textwrap.dedent(b) for b in re.findall(r"```toml\n(.*?)```", section, re.S)]
    generated = template(degree_fmus["units"], tmp_path / "t.toml", capsys).splitlines()
    excerpt = [line for line in blocks[0].splitlines() if line.strip()]
    assert excerpt and all(line in generated for line in excerpt)
    assert [line for line in blocks[1].splitlines() if line.strip()] == [new for _, new in DEGREE_EDITS]
    stated = [line for line in blocks[2].splitlines() if line.strip()]
    assert stated == [UNITLESS_EDITS[1][1], UNITLESS_EDITS[2][1]]


def test_fmu_check_of_a_foreign_fmu_without_a_mapping_says_how_to_write_one(degree_fmus, capsys):
    """Issue #23: it gave 47 errors whose candidates were noise ('p'; candidates: up)."""
    fmu = degree_fmus["units"]
    assert main(["fmu", "check", str(fmu)]) == 1
    assert capsys.readouterr().out.splitlines()[1:] == [
        f"  error: mapping: {fmu.name} has none of our plant's variables (thruster_cmd_1, x, phi, u, ...), so it needs "
        f"a mapping file; write one from its variables: sqs-cosim fmu mapping {fmu} --out DegreeNewtonPlant.toml, "
        "edit it, then check it with --mapping DegreeNewtonPlant.toml"]


def test_the_candidates_of_a_role_are_scored_as_the_template_scores_them(degree_fmus):
    import dataclasses

    from fmpy import read_model_description

    from sqs_cosim.mapping.check import check_mapping
    from sqs_cosim.mapping.plant_mapping import builtin_mapping

    md = read_model_description(str(degree_fmus["units"]))
    problems = check_mapping(md, dataclasses.replace(builtin_mapping(), builtin=False))
    assert len(problems) == 47
    for line in ("outputs.angular_velocity[1]: the FMU has no variable 'p'; candidates: roll_rate",
                 "outputs.euler[3]: the FMU has no variable 'psi'; candidates: yaw_deg, heading_deg",
                 "outputs.linear_velocity[1]: the FMU has no variable 'u'; candidates: surge_speed",
                 "start.euler[1]: the FMU has no variable 'phi0'; candidates: init_roll_deg",
                 "inputs.thrusters (thruster 3): the FMU has no variable 'thruster_cmd_3'; candidates: motor_force_3"):
        assert line in problems
    # Nothing fits the quaternion or the current by name: no list of unrelated variables.
    assert "outputs.quaternion[1]: the FMU has no variable 'q_w'" in problems


# -- the scoring, on made-up model descriptions -------------------------------------------------

def _variable(name, causality="output", unit=None, dimensions=(), variability="continuous", initial=None):
    import types

    return types.SimpleNamespace(name=name, causality=causality, type="Float64", unit=unit, declaredType=None,
                                 variability=variability, initial=initial, dimensions=list(dimensions),
                                 derivative=None, min=None, max=None, start=None)


def _description(*variables):
    import types

    return types.SimpleNamespace(modelVariables=list(variables), unitDefinitions=[])


def test_names_are_read_as_words():
    from sqs_cosim.mapping.template import words

    assert words("start_vel_fwd") == ["start", "vel", "fwd"]
    assert words("rollRateDeg") == ["roll", "rate", "deg"]
    assert words("thruster_cmd_1") == ["thruster", "cmd", "1"]
    assert words("phi0") == ["phi", "0"]
    assert words("vx") == ["vel", "x"] and words("qw") == ["quat", "w"]


def test_the_template_reads_frames_and_kinds_from_the_names_and_lists_what_it_cannot_map():
    from sqs_cosim.mapping.template import build_template, mapping_template

    md = _description(
        *(_variable(f"T{k}", "input", "N") for k in range(1, 7)),
        *(_variable(n, unit="m") for n in ("posX", "posY", "posZ")),  # no world axis word: NED assumed
        *(_variable(n, unit="deg") for n in ("roll", "pitch", "yaw")),
        *(_variable(n, unit="m/s") for n in ("vel_east", "vel_north", "vel_up")),  # world velocities, ENU
        *(_variable(n, unit="m/s") for n in ("u_dot", "v_dot", "w_dot")),  # derivatives: no state
        *(_variable(n, "local") for n in ("p", "q", "r")),  # locals without a unit: unsure
        _variable("forces", "output", "N", dimensions=[object()]),
    )
    t = build_template(md, "made_up.fmu")
    assert t.world == "ENU"  # the velocities say so; x/y/z read as east, north, up
    assert t.quantity == "thrust_n" and len(t.thrusters.variables) == 6
    assert t.outputs["linear_velocity"].variables == ["vel_east", "vel_north", "vel_up"]
    assert t.outputs["linear_velocity"].frame == "world ENU"
    assert t.outputs["angular_velocity"].variables == ["p", "q", "r"] and not t.outputs["angular_velocity"].sure
    text = mapping_template(md, "made_up.fmu")
    tomllib.loads(text)
    assert '# angular_velocity = ["p", "q", "r"]    # unsure: ' in text
    assert 'linear_velocity_frame = "world"' in text
    assert "# slots = [1, 2, 3, 4, 5, 6]" in text
    assert text.rstrip().endswith("# Arrays, which a mapping does not map (scalars only): forces")
