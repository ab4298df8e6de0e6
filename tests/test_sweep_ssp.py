"""A sweep takes an SSP plant (issue #23: `unknown key 'plant.ssp'`): `plant.ssp` and
`plant.mapping` as `sqs-cosim run --ssp --mapping` take them, chosen and checked by the run's
own `PlantSource` (run_plan.choose_plant). A bare .ssd travels to the workers packed with its
FMUs as one .ssp; its cases give the figures of the same runs in this process."""

from __future__ import annotations

import json
import shutil

import pytest
from conftest import THIRD_PARTY_DIR

from sqs_cosim.cli import main
from sqs_cosim.experiment import load_experiment
from sqs_cosim.fmu.ssd import packed_system
from sqs_cosim.run_plan import PlantSource, RunOptions
from sqs_cosim.sweep.results import read_cases
from sqs_cosim.sweep.task import FIGURES
from sqs_cosim.tracking_run import InProcessMode, run_tracking

TRACKING = tuple(name for name in FIGURES if name != "wall_time_s")
SWEEP = """
[sweep]
experiment = "helix"

[[sweep.grid]]
key = "plant.ssp"
values = ["auv_system.ssd"]

[[sweep.grid]]
key = "plant.mapping"
values = ["{mapping}"]

[[sweep.grid]]
key = "controller.adaptation_gain"
values = [0.0, 5000.0]

[[sweep.grid]]
key = "experiment.duration_s"
values = [0.5]
"""


@pytest.fixture(scope="module")
def bare_ssd(tmp_path_factory):
    """tests/third_party_fmus/auv_system.ssd with its two FMUs under resources/, as a user keeps it."""
    from pythonfmu.builder import FmuBuilder as Fmi2Builder
    from pythonfmu3.builder import FmuBuilder as Fmi3Builder

    folder = tmp_path_factory.mktemp("system")
    resources = folder / "resources"
    resources.mkdir()
    Fmi2Builder.build_FMU(THIRD_PARTY_DIR / "thruster_model.py", dest=resources)
    Fmi3Builder.build_FMU(THIRD_PARTY_DIR / "hull_model.py", dest=resources,
                          project_files=[str(THIRD_PARTY_DIR / "vehicle_rk4.py")])
    shutil.copy(THIRD_PARTY_DIR / "auv_system.ssd", folder / "auv_system.ssd")
    return folder / "auv_system.ssd"


def test_a_sweep_over_an_ssp_plant_gives_the_figures_of_run_ssp(bare_ssd, tmp_path, capsys):
    mapping = THIRD_PARTY_DIR / "auv_system.toml"
    sweep = bare_ssd.parent / "sweep.toml"
    sweep.write_text(SWEEP.format(mapping=mapping.as_posix()))
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--keep-results"]) == 0, \
        capsys.readouterr().err
    assert "2 cases: 2 run, 0 failed" in capsys.readouterr().out
    rows = read_cases(out / "cases.csv")
    assert [row["controller.adaptation_gain"] for row in rows] == [0.0, 5000.0]
    for row in rows:  # each case as `sqs-cosim run --in-process --ssp auv_system.ssd --mapping ...` gives it
        experiment = load_experiment().with_changes(duration_s=0.5,
                                                    controller={"adaptation_gain": row["controller.adaptation_gain"]})
        single = run_tracking(experiment, tmp_path / row["case"], InProcessMode(), PlantSource.ssp(bare_ssd, mapping),
                              RunOptions(plots=False, progress=False))
        assert row["complete"] and {name: row[name] for name in TRACKING} == {name: single[name] for name in TRACKING}
        kept = json.loads((out / "cases" / row["case"] / "summary.json").read_text())
        assert kept["fmu"] is None and kept["ssp"]["file"] == str(bare_ssd) and kept["mapping"] == str(mapping)
        assert f"--ssp {bare_ssd} --mapping {mapping}" in (out / "cases" / row["case"] / "experiment.toml").read_text()


def test_a_bare_ssd_packs_to_the_same_bytes_every_time(bare_ssd):
    name, data = packed_system(bare_ssd)
    assert name == "auv_system.ssp" and packed_system(bare_ssd) == (name, data)  # one system, one case id


def test_the_plant_keys_are_held_as_run_holds_its_flags(bare_ssd, tmp_path, capsys):
    base = '[sweep]\nexperiment = "helix"\n[[sweep.grid]]\nkey = "plant.ssp"\nvalues = ["{ssd}"]\n'
    path = tmp_path / "no_mapping.toml"
    path.write_text(base.format(ssd=bare_ssd.as_posix()))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == (
        f"sqs-cosim: error: {path}: case plant.ssp = {bare_ssd}: plant.ssp needs plant.mapping: a mapping file that "
        "names the system's connectors (docs/swapping-fmus.md#systems-of-fmus-ssp)\n")
    both = path.with_name("both.toml")
    both.write_text(base.format(ssd=bare_ssd.as_posix()) + '[[sweep.grid]]\nkey = "plant.fmu"\nvalues = ["x.fmu"]\n')
    (tmp_path / "x.fmu").write_bytes(b"")
    assert main(["sweep", str(both), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.endswith("plant.fmu and plant.ssp both name the plant; give one\n")
