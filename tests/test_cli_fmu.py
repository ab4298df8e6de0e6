"""`sqs-cosim fmu build | validate | info` as a user runs them: exit codes and messages."""

import subprocess
import sys
import zipfile

import pytest

from sqs_cosim.cli import main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sqs_cosim", *args], capture_output=True, text=True, timeout=120)


def test_build_prints_both_fmu_paths(tmp_path, capsys):
    assert main(["fmu", "build", "--out", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines == [f"FMI 2.0: {tmp_path / 'sqs_plant_fmi2.fmu'}", f"FMI 3.0: {tmp_path / 'sqs_plant_fmi3.fmu'}"]
    assert all(zipfile.is_zipfile(tmp_path / name) for name in ("sqs_plant_fmi2.fmu", "sqs_plant_fmi3.fmu"))


@pytest.mark.parametrize("version", [2, 3])
def test_validate_reports_no_problem_for_the_plant(plant_fmus, version, capsys):
    assert main(["fmu", "validate", str(plant_fmus[version])]) == 0
    assert capsys.readouterr().out.strip() == f"{plant_fmus[version]}: 0 problems"


def test_info_lists_variables_with_units_and_starts(plant_fmus, capsys):
    assert main(["fmu", "info", str(plant_fmus[3])]) == 0
    out = capsys.readouterr().out
    assert "FMI 3.0, coSimulation" in out
    rows = {line.split()[0]: line.split() for line in out.splitlines()[3:]}
    assert rows["mass"][1:6] == ["parameter", "fixed", "Float64", "kg", "11.5"]
    assert rows["thruster_cmd_1"][1:6] == ["input", "continuous", "Float64", "1", "0.0"]
    assert rows["Z_wdot"][5] == "-14.57"


@pytest.mark.processes  # the command as a user runs it
def test_user_mistakes_give_one_line_and_exit_2(tmp_path):
    not_zip = tmp_path / "plant.fmu"
    not_zip.write_text("hello")
    empty_zip = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty_zip, "w") as archive:
        archive.writestr("readme.txt", "no model description")
    for args, message in (
        (["fmu", "info", str(tmp_path / "missing.fmu")], f"no such FMU: {tmp_path / 'missing.fmu'}"),
        (["fmu", "validate", str(not_zip)], f"{not_zip} is not an FMU (not a zip archive)"),
        (["fmu", "info", str(empty_zip)], f"{empty_zip} is not an FMU (no modelDescription.xml at its top level)"),
    ):
        result = run_cli(*args)
        assert result.returncode == 2
        assert result.stderr == f"sqs-cosim: error: {message}\n"
        assert "Traceback" not in result.stderr


@pytest.mark.processes
def test_info_into_a_pipe_closed_early_ends_quietly(plant_fmus):
    """`sqs-cosim fmu info X | head -1` (issue #27: a BrokenPipeError traceback): the status a
    shell gives a process ended by SIGPIPE, and nothing on stderr. The pipe's reading end is
    closed before the command writes, so every write meets the closed pipe (no race)."""
    import os

    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        result = subprocess.run([sys.executable, "-m", "sqs_cosim", "fmu", "info", str(plant_fmus[2])],
                                stdout=write_end, stderr=subprocess.PIPE, timeout=60)
    finally:
        os.close(write_end)
    assert result.returncode == 141
    assert result.stderr == b""
