"""Bad input, as a user types it: one line on stderr, exit 2, no traceback, and nothing left
behind (no results folder, no design file, no process); and faults that end a run with the
truth in summary.json, every row written so far kept."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time

import pytest
from mavlink_tools import PYTHON, launched_run, result_rows, wait_for_file, writer_of

from sqs_cosim.cli import main
from sqs_cosim.experiment import default_experiment_path


def _refused(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sqs-cosim: error: ") and message in err and "\n" not in err, err


@pytest.fixture
def a_file(tmp_path):
    path = tmp_path / "a_file"
    path.write_text("not a folder\n")
    return path


@pytest.mark.parametrize("mode", [["run", "--in-process"], ["run"], ["plant", "--link", "udp:127.0.0.1:0"]],
                         ids=["in-process", "mavlink", "plant"])
def test_an_out_that_is_a_file_or_lies_under_one_is_refused_in_every_mode(mode, a_file, tmp_path, capsys):
    _refused(mode + ["--out", str(a_file)], f"--out {a_file} is a file, not a folder: give a folder", capsys)
    _refused(mode + ["--out", str(a_file / "run")], f"lies under {a_file}, which is a file", capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_an_out_that_cannot_be_created_is_refused(capsys):
    _refused(["run", "--in-process", "--out", "/proc/sqs-cosim-results"], "--out /proc/sqs-cosim-results cannot be created",
             capsys)


def test_a_damaged_or_foreign_design_file_is_named(tmp_path, capsys):
    (tmp_path / "random.npz").write_bytes(os.urandom(2000))
    _refused(["run", "--in-process", "--design", str(tmp_path / "random.npz"), "--out", str(tmp_path / "out")],
             "random.npz is not a controller design (.npz) file; make one with 'sqs-cosim design'", capsys)
    assert main(["design", "--duration", "20", "--out", str(tmp_path / "d20.npz")]) == 0
    (tmp_path / "cut.npz").write_bytes((tmp_path / "d20.npz").read_bytes()[:1500])
    _refused(["run", "--in-process", "--design", str(tmp_path / "cut.npz"), "--out", str(tmp_path / "out")],
             "cut.npz is damaged or incomplete", capsys)
    assert not (tmp_path / "out").exists()


def test_a_design_for_another_experiment_is_refused_naming_each_mismatch(tmp_path, capsys):
    assert main(["design", "--duration", "20", "--out", str(tmp_path / "d20.npz")]) == 0
    capsys.readouterr()
    for mode in (["run", "--in-process"], ["run"]):  # a 20 s design on the 150 s experiment
        _refused(mode + ["--design", str(tmp_path / "d20.npz"), "--out", str(tmp_path / "out")],
                 "the design file was made for another experiment: duration_s (20 in the design, 150 here)", capsys)
    config = tmp_path / "spacing2.toml"
    config.write_text(default_experiment_path().read_text().replace("spacing_s = 5.0", "spacing_s = 2.0"))
    assert "spacing_s = 2.0" in config.read_text()
    _refused(["run", "--in-process", "--config", str(config), "--duration", "20", "--design", str(tmp_path / "d20.npz"),
              "--out", str(tmp_path / "out")], "spacing_s (5 in the design, 2 here)", capsys)
    assert not (tmp_path / "out").exists()


def test_a_run_too_long_to_hold_is_refused_with_the_reason(tmp_path, capsys):
    _refused(["run", "--in-process", "--duration", "1e12", "--out", str(tmp_path / "out")],
             "a duration of 1e+12 s is 1e+14 controller periods of 0.01 s; one run holds at most 1e+07", capsys)
    config = tmp_path / "long.toml"
    config.write_text(default_experiment_path().read_text().replace("duration_s = 150.0", "duration_s = 1e300"))
    _refused(["run", "--config", str(config), "--out", str(tmp_path / "out")], "controller periods", capsys)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("edit, message", [
    (("spacing_s = 5.0", "spacing_s = 1e-9"),
     "'controller.spacing_s' = 1e-09 s gives 1.5e+11 nominal points over 150 s; the design solves one SQS problem "
     "per point and takes at most 10000: space them wider"),
    (("plant_step_s = 0.01 ", "plant_step_s = 1e-12 "),
     "'experiment.plant_step_s' = 1e-12 s is 1e+10 plant steps per controller period of 0.01 s, more than 100000: "
     "give a larger plant step"),
])
def test_work_without_bound_is_refused_at_load(tmp_path, capsys, edit, message):
    """Issue #27: spacing_s = 1e-9 died allocating 1 TiB; a 1e-12 s plant step would never end."""
    config = tmp_path / "unbounded.toml"
    text = default_experiment_path().read_text()
    assert edit[0] in text
    config.write_text(text.replace(*edit))
    for argv in (["design", str(config), "--out", str(tmp_path / "d.npz")],
                 ["run", "--in-process", "--config", str(config), "--out", str(tmp_path / "out")]):
        _refused(argv, message, capsys)
    assert not (tmp_path / "out").exists() and not (tmp_path / "d.npz").exists()


@pytest.mark.parametrize("argv, message", [
    (["--tlog", "{dir}"], "--tlog {dir} is a folder: give a file name"),
    (["--tlog", "{file}/x.tlog"], "lies under {file}, which is a file"),
    (["--signing-key-file", "{file}"], "must hold exactly 32 bytes (raw, or 64 hex digits); it holds 13 bytes"),
    (["--gcs", "udpout:127.0.0.1"], "bad MAVLink endpoint 'udpout:127.0.0.1': expected SCHEME:HOST:PORT"),
])
def test_the_launcher_checks_every_flag_before_any_process_starts(argv, message, tmp_path, a_file, capsys):
    subs = {"dir": str(tmp_path), "file": str(a_file)}
    _refused(["run", "--out", str(tmp_path / "out")] + [a.format(**subs) for a in argv], message.format(**subs),
             capsys)
    assert not (tmp_path / "out").exists()


def test_a_plant_whose_link_cannot_open_leaves_nothing_behind(tmp_path, a_file, capsys):
    out = tmp_path / "plant"
    _refused(["plant", "--link", "udp:127.0.0.1", "--out", str(out)], "bad MAVLink endpoint 'udp:127.0.0.1'", capsys)
    _refused(["plant", "--link", "udp:127.0.0.1:0", "--signing-key-file", str(a_file), "--out", str(out)],
             "must hold exactly 32 bytes", capsys)
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    try:
        port = taken.getsockname()[1]
        _refused(["plant", "--link", f"udp:127.0.0.1:{port}", "--out", str(out)],
                 f"cannot open MAVLink endpoint udp:127.0.0.1:{port}: Address already in use", capsys)
    finally:
        taken.close()
    assert not out.exists()


# -- faults ------------------------------------------------------------------------------

@pytest.mark.processes
def test_killing_the_result_writer_ends_an_in_process_run_with_the_truth(tmp_path):
    out = tmp_path / "run"
    run = subprocess.Popen(PYTHON + ["run", "--in-process", "--realtime", "5", "--duration", "30", "--no-plots",
                                     "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        writer = writer_of(run.pid)
        while result_rows(out / "result.csv") < 50:
            time.sleep(0.02)
        os.kill(writer, signal.SIGKILL)
        stdout, stderr = run.communicate(timeout=60)
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 1
    assert "Traceback" not in stderr and stderr.strip().count("\n") == 0, stderr
    assert "run incomplete: the result writer for" in stderr and "killed by signal 9" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and "result writer" in summary["reason"]
    assert result_rows(out / "result.csv") >= 50  # what the writer had written stays


@pytest.mark.processes
def test_killing_the_plant_side_result_writer_ends_a_mavlink_run_with_the_truth(tmp_path):
    out = tmp_path / "run"
    with launched_run(out, "--realtime", "5", "--duration", "30") as (launcher, pids):
        writer = writer_of(pids["plant"])
        while result_rows(out / "result.csv") < 50:
            time.sleep(0.02)
        os.kill(writer, signal.SIGKILL)
        stdout, stderr = launcher.communicate(timeout=60)
    assert launcher.returncode == 1 and "Traceback" not in stderr
    assert "run incomplete: the result writer for" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and "result writer" in summary["reason"]
    assert summary["processes"]["plant"]["exit"] == 1  # it ended the run itself, it did not die


@pytest.mark.processes
def test_nothing_outside_the_results_folder_outlives_a_sigkilled_launcher(tmp_path):
    out = tmp_path / "run"
    tmp = tmp_path / "tmp"  # the run's own temporary folder, which nothing else on the machine uses
    tmp.mkdir()
    launcher = subprocess.Popen(PYTHON + ["run", "--realtime", "--duration", "30", "--no-plots", "--out", str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ | {"TMPDIR": str(tmp)})
    try:
        pids = json.loads(wait_for_file(out / "processes.json", 60, launcher))
        launcher.kill()
        launcher.wait(10)
        deadline = time.monotonic() + 30
        while any(os.path.exists(f"/proc/{pid}") and open(f"/proc/{pid}/stat").read().split()[2] != "Z"
                  for pid in pids.values()):
            assert time.monotonic() < deadline, "a child outlived its launcher"
            time.sleep(0.05)
    finally:
        if launcher.poll() is None:
            launcher.kill()
    assert list(tmp.iterdir()) == []  # the FMU's extraction folder went with the plant
    assert not list(out.rglob("plant.port"))  # read and removed as soon as the controller was started
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False  # the plant, stopped with its launcher, said so


@pytest.mark.parametrize("edit, message", [
    (('vehicle = "bluerov2_heavy"', 'vehicle = "no_such_vehicle"'),
     "'experiment.vehicle' = 'no_such_vehicle' is neither a packaged vehicle (e.g. 'bluerov2_heavy') nor an existing file"),
    (('nominal_vehicle = ""', 'nominal_vehicle = "no_such_model"'),
     "'nominal_vehicle' = 'no_such_model' is neither a packaged vehicle (e.g. 'bluerov2_heavy') nor an existing file"),
])
def test_a_vehicle_that_is_neither_packaged_nor_a_file_is_named(edit, message, tmp_path, capsys):
    config = tmp_path / "experiment.toml"
    text = default_experiment_path().read_text()
    assert edit[0] in text
    config.write_text(text.replace(edit[0], edit[1], 1))
    _refused(["run", "--in-process", "--config", str(config), "--out", str(tmp_path / "out")], message, capsys)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("edit, message", [
    (("adaptation_gain = 2000.0 ", "adaptation_gain = 1e308 "),
     "[controller]: 'adaptation_gain' (Gamma) must be at most 1e+12 (the paper's are 2e3 to 5e3), got 1e+308"),
    (("disturbance_gain = 30.0", "disturbance_gain = 1e300"), "'disturbance_gain' must be at most 1e+12, got 1e+300"),
])
def test_a_gain_that_would_overflow_the_update_is_refused_at_load(tmp_path, capsys, edit, message):
    """Issue #27: Gamma = 1e308 was blamed on the restoring gain, then ran and failed at t = 0."""
    config = tmp_path / "gain.toml"
    text = default_experiment_path().read_text()
    assert edit[0] in text
    config.write_text(text.replace(*edit))
    _refused(["run", "--in-process", "--config", str(config), "--out", str(tmp_path / "out")], message, capsys)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, flag", [
    (["run", "--duration", "1", "--no-plots", "--tlog", "/proc/sqs-cosim-test.tlog"], "--tlog"),
    (["design", "--out", "/proc/sqs-cosim-test.npz"], "--out"),
])
def test_an_output_file_in_a_folder_that_takes_none_is_refused_before_anything_starts(tmp_path, capsys, argv, flag):
    """Issue #23: --tlog /proc/x.tlog passed the permission check, the plant died and left files."""
    out = tmp_path / "out"
    args = argv + (["--out", str(out)] if argv[0] == "run" else [])
    _refused(args, f"{flag} /proc/sqs-cosim-test.{argv[-1].rsplit('.', 1)[1]} cannot be written: ", capsys)
    assert not out.exists()
