"""Broken FMUs and mappings, built at test time from our own FMU: each gives its one clear
error (`sqs-cosim: error: ...`, one line, exit 2, no traceback) from `run --fmu`, and
`fmu check` lists it with a non-zero exit."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from sqs_cosim.cli import main


def rezip(source: Path, target: Path, edit) -> Path:
    """A copy of the FMU `source` with each member passed through edit(name, data) -> data | None."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as new:
        for item in old.infolist():
            data = edit(item.filename, old.read(item.filename))
            if data is not None:
                new.writestr(item.filename, data)
    return target


def write_mapping(path: Path, thrusters: list[str], position=("x", "y", "z")) -> Path:
    names = lambda values: "[" + ", ".join(f'"{v}"' for v in values) + "]"  # noqa: E731
    path.write_text(f"""
[inputs.thrusters]
variables = {names(thrusters)}
[outputs]
position = {names(position)}
euler = ["phi", "theta", "psi"]
linear_velocity = ["u", "v", "w"]
angular_velocity = ["p", "q", "r"]
[start]
position = ["x0", "y0", "z0"]
euler = ["phi0", "theta0", "psi0"]
linear_velocity = ["u0", "v0", "w0"]
angular_velocity = ["p0", "q0", "r0"]
""")
    return path


@pytest.fixture(scope="module")
def broken(plant_fmus, tmp_path_factory) -> dict[str, tuple[Path, Path | None, str]]:
    """name -> (FMU, mapping or None, the message the user must see)."""
    ours = plant_fmus[2]
    out = tmp_path_factory.mktemp("broken")
    (out / "not_a_zip.fmu").write_text("hello")
    with zipfile.ZipFile(out / "no_description.fmu", "w") as archive:
        archive.writestr("readme.txt", "no model description")

    def patch_symbol(name, data):
        # The export's name changed in the dynamic symbol table: the library no longer has it.
        return data.replace(b"fmi2DoStep", b"fmi2DoStap") if name.endswith(".so") else data

    def model_exchange_with_events(name, data):
        if name != "modelDescription.xml":
            return data
        text = data.decode()
        text = text.replace('numberOfEventIndicators="0"', 'numberOfEventIndicators="1"')
        text = text.replace("<CoSimulation ", "<ModelExchange ").replace("</CoSimulation>", "</ModelExchange>")
        return text.encode()

    cases = {
        "missing file": (out / "missing.fmu", None, f"no such FMU: {out / 'missing.fmu'}"),
        "not a zip": (out / "not_a_zip.fmu", None, "is not an FMU (not a zip archive)"),
        "no modelDescription.xml": (out / "no_description.fmu", None, "no modelDescription.xml at its top level"),
        "no binary for this platform": (
            rezip(ours, out / "no_binary.fmu", lambda n, d: None if n.startswith("binaries/") else d), None,
            "no_binary.fmu has no binary for this platform: binaries/linux64/sqs_plant.so is missing (it has no binaries)"),
        "a missing FMI symbol": (
            rezip(ours, out / "no_symbol.fmu", patch_symbol), None, "fmi2DoStep"),
        "FMI 1.0": (
            rezip(ours, out / "fmi1.fmu", lambda n, d: d.replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"')
                  if n == "modelDescription.xml" else d), None,
            "fmi1.fmu is an FMI 1.0 FMU; sqs-cosim runs FMI 2.0 and 3.0 FMUs"),
        "no fmiVersion": (
            rezip(ours, out / "no_version.fmu", lambda n, d: d.replace(b'fmiVersion="2.0"', b"")
                  if n == "modelDescription.xml" else d), None,
            "no_version.fmu: its modelDescription.xml has no fmiVersion attribute; an FMI 2.0 or 3.0 FMU "
            "declares it on <fmiModelDescription>"),
        "model exchange only, wrapper unavailable": (
            rezip(ours, out / "me_events.fmu", model_exchange_with_events), None,
            "me_events.fmu is a model-exchange-only FMU with 1 event indicator(s)"),
        "a mapping naming an absent variable": (
            ours, write_mapping(out / "absent.toml", [f"thruster_cmd_{k}" for k in range(1, 8)] + ["thruster_cmd_9"]),
            "inputs.thrusters (thruster 8): the FMU has no variable 'thruster_cmd_9'; candidates: thruster_cmd_8"),
        "a mapping using a parameter as an input": (
            ours, write_mapping(out / "parameter.toml", ["thruster_cmd_1", "mass"]),
            "inputs.thrusters (thruster 2): 'mass' is a parameter, not an input"),
        "a unit mismatch": (
            ours, write_mapping(out / "units.toml", ["thruster_cmd_1"], position=("x", "y", "u")),
            "outputs.position[3]: the FMU declares 'u' in m/s, the role needs m"),
    }
    return cases


CASES = ["missing file", "not a zip", "no modelDescription.xml", "no binary for this platform",
         "a missing FMI symbol", "FMI 1.0", "no fmiVersion", "model exchange only, wrapper unavailable",
         "a mapping naming an absent variable", "a mapping using a parameter as an input", "a unit mismatch"]


@pytest.mark.parametrize("case", CASES)
def test_run_refuses_a_broken_plant_with_one_line(broken, case, tmp_path, capsys):
    fmu, mapping, message = broken[case]
    args = ["run", "--in-process", "--duration", "1", "--no-plots", "--out", str(tmp_path / "out"), "--fmu", str(fmu)]
    if mapping is not None:
        args += ["--mapping", str(mapping)]
    assert main(args) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sqs-cosim: error: "), captured.err
    assert message in lines[0]
    assert not (tmp_path / "out" / "result.csv").exists()


@pytest.mark.parametrize("case", CASES[3:])
def test_fmu_check_lists_the_problem_and_fails(broken, case, capsys):
    fmu, mapping, message = broken[case]
    code = main(["fmu", "check", str(fmu)] + (["--mapping", str(mapping)] if mapping else []))
    captured = capsys.readouterr()
    if case in ("FMI 1.0", "no fmiVersion"):  # not an FMU it can look into: the one-line error
        assert code == 2 and message in captured.err
        return
    assert code == 1
    assert message in captured.out, captured.out


@pytest.mark.processes
def test_a_broken_fmu_gives_no_traceback_from_the_command(broken):
    fmu, _, message = broken["a missing FMI symbol"]
    result = subprocess.run([sys.executable, "-m", "sqs_cosim", "run", "--in-process", "--fmu", str(fmu)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr and message in result.stderr


@pytest.mark.processes
def test_a_plant_fmu_that_crashes_the_run_leaves_its_steps_and_says_so(crashing_fmu, tmp_path):
    """The FMU kills `run --in-process` with SIGSEGV at t = 1 s: nothing in the process can
    speak after that, but result.csv holds the 100 steps before it and the result writer marks
    summary.json (it said "running") with why the run ended; over MAVLink the launcher names
    the signal."""
    import json
    import os
    import signal
    import time

    from conftest import CRASH_VARIABLE

    from sqs_cosim.cosim.summary import ENDED_EARLY

    for mode, reason in ((["--in-process"], ENDED_EARLY), ([], "plant process died (killed by SIGSEGV)")):
        out = tmp_path / ("in-process" if mode else "mavlink")
        run = subprocess.run([sys.executable, "-m", "sqs_cosim", "run", *mode, "--fmu", str(crashing_fmu),
                              "--out", str(out), "--duration", "3", "--no-plots"], capture_output=True, text=True,
                             timeout=120, env=os.environ | {CRASH_VARIABLE: "1"})
        assert run.returncode == (-signal.SIGSEGV if mode else 1), run.stderr[-2000:]
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and json.loads((out / "summary.json").read_text())["reason"] == "running":
            time.sleep(0.05)  # the writer outlives the run by a moment
        summary = json.loads((out / "summary.json").read_text())
        assert (summary["complete"], summary["reason"]) == (False, reason)
        rows = (out / "result.csv").read_text().splitlines()[1:]
        assert len(rows) == 100 and float(rows[-1].split(",")[0]) == 0.99  # t = 0 .. 0.99 s


def test_a_mapping_that_leaves_a_thruster_of_the_layout_unmapped_is_refused(plant_fmus, tmp_path, capsys):
    """Issue #23: a six-thruster mapping with the default heavy8 layout ran 'complete' and 5x
    worse, the commands of thrusters 1 and 5 dropped. Refused by run and by fmu check; the
    layout of the mapped thrusters runs."""
    six = [2, 3, 4, 6, 7, 8]
    mapping = write_mapping(tmp_path / "six.toml", [f"thruster_cmd_{k}" for k in six])
    text = mapping.read_text().replace("[outputs]", f"slots = {six}\n[outputs]", 1)
    mapping.write_text(text)
    message = (f"the experiment's layout 'heavy8' drives thrusters 1, 5, which the mapping {mapping} does not map "
               "(its slots: 2, 3, 4, 6, 7, 8); set controller.layout to the FMU's thrusters (the vehicle file's "
               "[thrusters.layouts]) or map them")
    out = tmp_path / "out"
    assert main(["run", "--in-process", "--duration", "1", "--no-plots", "--fmu", str(plant_fmus[2]),
                 "--mapping", str(mapping), "--out", str(out)]) == 2
    assert capsys.readouterr().err == f"sqs-cosim: error: {message}\n"
    assert not out.exists()
    assert main(["fmu", "check", str(plant_fmus[2]), "--mapping", str(mapping)]) == 1
    assert message in capsys.readouterr().out
    config = tmp_path / "six_layout.toml"
    from sqs_cosim.experiment import default_experiment_path

    config.write_text(default_experiment_path().read_text().replace('layout = "heavy8"', 'layout = "six"'))
    assert 'layout = "six"' in config.read_text()
    assert main(["run", "--in-process", "--duration", "1", "--no-plots", "--config", str(config), "--fmu",
                 str(plant_fmus[2]), "--mapping", str(mapping), "--out", str(out)]) == 0
