"""Tracking runs on the plant FMU (in-process mode): the paper's claims, the results folder,
determinism, and what a user sees when a run or its config goes wrong."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from sqs_cosim.cli import main
from sqs_cosim.experiment import load_experiment
from sqs_cosim.plots import read_result
from sqs_cosim.run_plan import RunOptions
from sqs_cosim.tracking_run import InProcessMode, run_tracking

INITIAL_ERROR = np.array([0.5, 0.5, 0.5, 0.1, 0.15, 0.2])
SUMMARY_KEYS = {"mode", "complete", "steps", "sim_time_s", "wall_time_s", "real_time_factor", "gamma", "Gamma",
                "rms_position_error_m", "rms_position_error_final_third_m", "max_position_error_m",
                "final_position_error_m", "rms_attitude_error_rad", "saturated_steps"}


def experiment(duration_s, factor=0.5, gamma=0.0, initial_error=None, layout="six", fmi_version=2):
    return load_experiment().with_changes(
        duration_s=duration_s,
        fmi_version=fmi_version,
        initial_error=np.zeros(6) if initial_error is None else np.asarray(initial_error, dtype=float),
        controller={"nominal_added_mass_factor": factor, "nominal_damping_factor": factor,
                    "adaptation_gain": gamma, "layout": layout},
    )


def run(tmp_path, name, **kwargs):
    return run_tracking(experiment(**kwargs), tmp_path / name, InProcessMode(), options=RunOptions(plots=False, progress=False))


def test_exact_model_tracks_the_helix_within_a_millimetre(tmp_path):
    summary = run(tmp_path, "exact", duration_s=30.0, factor=1.0)
    assert summary["complete"] and summary["steps"] == 3000
    assert summary["max_position_error_m"] < 1e-3
    assert summary["rms_attitude_error_rad"] < 1e-3


def test_exact_model_recovers_from_an_initial_error(tmp_path):
    summary = run(tmp_path, "exact_initial", duration_s=30.0, factor=1.0, initial_error=INITIAL_ERROR)
    initial = np.linalg.norm(INITIAL_ERROR[:3])
    assert summary["max_position_error_m"] == pytest.approx(initial, rel=1e-9)  # the first row
    assert summary["final_position_error_m"] < 0.01 * initial


def test_adaptation_cuts_the_steady_error_with_half_the_model(tmp_path):
    fixed = run(tmp_path, "gamma0", duration_s=90.0, gamma=0.0)
    adaptive = run(tmp_path, "gamma2e3", duration_s=90.0, gamma=2e3)
    fast = run(tmp_path, "gamma5e3", duration_s=90.0, gamma=5e3)
    # Gamma = 0 leaves a bounded steady error (the prototype: 2.5 mm) ...
    assert 1e-3 < fixed["rms_position_error_final_third_m"] < 5e-3
    assert fixed["final_position_error_m"] < 5e-3
    # ... that adaptation cuts at least threefold; the faster gain stays stable and better still.
    assert adaptive["rms_position_error_final_third_m"] * 3 <= fixed["rms_position_error_final_third_m"]
    assert fast["rms_position_error_final_third_m"] < adaptive["rms_position_error_final_third_m"]
    assert fast["final_position_error_m"] < 1e-3


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_adaptation_does_not_diverge_from_an_initial_error(tmp_path, sign):
    summary = run(tmp_path, f"initial_{sign:+g}", duration_s=60.0, gamma=2e3, initial_error=sign * INITIAL_ERROR)
    assert summary["complete"]
    assert summary["final_position_error_m"] < 0.01


def test_results_folder_holds_csv_summary_design_and_plots(tmp_path):
    out = tmp_path / "run"
    summary = run_tracking(experiment(5.0, gamma=2e3), out, InProcessMode(), options=RunOptions(progress=False))
    assert SUMMARY_KEYS <= set(summary)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["mode"] == "in-process" and on_disk["complete"] is True and on_disk["steps"] == 500
    assert on_disk["Gamma"] == 2000.0 and on_disk["gamma"] == pytest.approx(summary["gamma"])
    result = read_result(out / "result.csv")
    header = (out / "result.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time" and header[1:7] == ["x", "y", "z", "phi", "theta", "psi"]
    assert header[7:13] == [f"{n}_ref" for n in ("x", "y", "z", "phi", "theta", "psi")]
    np.testing.assert_array_equal(result["time"], np.arange(501) * 10_000 / 1e6)  # integer µs, to the stop time
    # Errors are reference minus actual at the same instant.
    np.testing.assert_allclose(result["e_x"], result["x_ref"] - result["x"], atol=1e-15)
    for name in ("tracking.png", "errors.png", "design.npz"):
        assert (out / name).stat().st_size > 1000


def test_runs_are_deterministic_and_fmi_versions_agree(tmp_path):
    a = run(tmp_path, "a", duration_s=10.0, gamma=2e3, initial_error=INITIAL_ERROR)
    b = run(tmp_path, "b", duration_s=10.0, gamma=2e3, initial_error=INITIAL_ERROR)
    c = run(tmp_path, "c", duration_s=10.0, gamma=2e3, initial_error=INITIAL_ERROR, fmi_version=3)
    assert a["complete"] and b["complete"] and c["complete"]
    assert (tmp_path / "a" / "result.csv").read_bytes() == (tmp_path / "b" / "result.csv").read_bytes()
    assert (tmp_path / "a" / "result.csv").read_bytes() == (tmp_path / "c" / "result.csv").read_bytes()


def test_design_file_round_trip_gives_the_same_run(tmp_path, capsys):
    assert main(["design", "--duration", "3", "--out", str(tmp_path / "d.npz")]) == 0
    out = capsys.readouterr().out
    assert "gamma_i: 59.2694 .. 59.2694 (Eq. 8)" in out
    assert "gamma = 65.1963 = 1.1 x max gamma_i" in out
    args = ["run", "--in-process", "--duration", "3", "--no-plots"]
    assert main(args + ["--out", str(tmp_path / "designed"), "--design", str(tmp_path / "d.npz")]) == 0
    assert main(args + ["--out", str(tmp_path / "inline")]) == 0
    assert (tmp_path / "designed" / "result.csv").read_bytes() == (tmp_path / "inline" / "result.csv").read_bytes()


def cli(*args, **kwargs):
    return subprocess.run([sys.executable, "-m", "sqs_cosim", *args], capture_output=True, text=True,
                          timeout=120, **kwargs)


@pytest.mark.processes  # the command as a user runs it
@pytest.mark.parametrize(
    "edit, message",
    [
        ("duration_s = 150.0", "unknown key 'experiment.duration'"),
        ("adaptation_gain = 2000.0", "'adaptation_gain' (Gamma) must be >= 0, got -5.0"),
        ("layout = \"heavy8\"", "unknown thruster layout 'four'; this vehicle has: heavy8, six"),
        ("kind = \"helix\"", "trajectory: unknown kind 'spiral'"),
        ("gamma_margin = 1.1", "R"),
    ],
)
def test_bad_experiment_files_fail_with_one_line(tmp_path, edit, message):
    from sqs_cosim.experiment import default_experiment_path

    replacement = {
        "duration_s = 150.0": "duration = 150.0",
        "adaptation_gain = 2000.0": "adaptation_gain = -5.0",
        "layout = \"heavy8\"": "layout = \"four\"",
        "kind = \"helix\"": "kind = \"spiral\"",
        "gamma_margin = 1.1": "gamma_margin = 1.1\nR = -1.0",
    }[edit]
    text = default_experiment_path().read_text()
    assert edit in text
    config = tmp_path / "bad.toml"
    config.write_text(text.replace(edit, replacement, 1))
    result = cli("run", "--in-process", "--config", str(config), "--out", str(tmp_path / "out"))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sqs-cosim: error: ") and message in lines[0]


@pytest.mark.processes
@pytest.mark.parametrize("signum, reason", [(signal.SIGTERM, "terminated (SIGTERM)"),
                                            (signal.SIGINT, "interrupted (SIGINT)")])
def test_a_signal_midway_leaves_every_completed_step(tmp_path, signum, reason):
    out = tmp_path / "killed"
    process = subprocess.Popen(
        [sys.executable, "-m", "sqs_cosim", "run", "--in-process", "--duration", "600", "--no-plots",
         "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 60
        csv = out / "result.csv"
        while time.monotonic() < deadline:
            if csv.exists() and csv.stat().st_size > 200_000:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the run did not start writing result.csv within 60 s")
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 1, stderr
    assert f"run incomplete: {reason}" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["reason"] == reason
    result = read_result(csv)
    rows = len(result["time"])
    assert rows == summary["steps"] > 100
    np.testing.assert_array_equal(result["time"], np.arange(rows) * 10_000 / 1e6)
    assert csv.read_text().endswith("\n")  # no half-written last line


def test_paper_command_draws_both_figures_and_the_table(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["paper", "--duration", "6", "--out", str(out)]) == 0
    cases = json.loads((out / "paper_summary.json").read_text())
    assert [(c["Gamma"], c["initial_error"]) for c in cases] == [
        (0.0, False), (2000.0, False), (5000.0, False), (0.0, True), (2000.0, True), (5000.0, True)]
    for case in cases:
        assert SUMMARY_KEYS <= set(case) and case["complete"] and case["layout"] == "six"
    assert all(case["max_position_error_m"] < 0.01 for case in cases[:3])
    assert all(case["max_position_error_m"] == pytest.approx(0.866, abs=1e-3) for case in cases[3:])
    for name in ("fig5.png", "fig6.png"):
        assert (out / name).stat().st_size > 10_000
    assert "Gamma" in capsys.readouterr().out


def test_a_run_without_result_csv_gives_the_same_figures(tmp_path):
    """What a sweep asks for a case whose folder it does not keep: the figures, no file."""
    with_file = run_tracking(experiment(3.0, gamma=2e3), tmp_path / "file", InProcessMode(), options=RunOptions(plots=False, progress=False))
    without = run_tracking(experiment(3.0, gamma=2e3), tmp_path / "none", InProcessMode(),
                           options=RunOptions(plots=False, progress=False, result_csv=False))
    assert not (tmp_path / "none" / "result.csv").exists() and (tmp_path / "file" / "result.csv").exists()
    for key in ("steps", "rms_position_error_m", "rms_position_error_final_third_m", "max_position_error_m",
                "final_position_error_m", "rms_attitude_error_rad", "saturated_steps", "theta_hat_final"):
        assert np.array_equal(without[key], with_file[key]), key
