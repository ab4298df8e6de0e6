"""A results folder has one writer (issue #27): two runs, a run and a sweep, or two MAVLink runs
with one --out used to mix their rows, keep one summary and cross-wire on one port file. The
second is now refused in one line naming the holder, before it writes anything, and the first
keeps every result."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from mavlink_tools import PYTHON, result_rows, wait_for_file

from sqs_cosim.errors import ConfigError
from sqs_cosim.plots import read_result
from sqs_cosim.results_lock import LOCK_NAME, results_folder_lock

SWEEP = """
[sweep]
experiment = "helix"

[[sweep.grid]]
key = "controller.adaptation_gain"
values = [0.0, 2000.0]
"""


def test_a_second_holder_is_refused_naming_the_first(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from pathlib import Path; from sqs_cosim.results_lock import results_folder_lock\n"
        f"with results_folder_lock(Path({str(tmp_path)!r})):\n"
        "    print('held', flush=True); time.sleep(60)\n")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ConfigError) as refused:
            with results_folder_lock(tmp_path):
                pass
        assert str(refused.value).startswith(f"--out {tmp_path} is being written by process {holder.pid} (-c")
        assert str(refused.value).endswith("); give another folder, or wait until that run ends")
    finally:
        holder.kill()
        holder.wait()
    with results_folder_lock(tmp_path):  # the kernel dropped it with the holder
        assert (tmp_path / LOCK_NAME).read_text().startswith(f"{os.getpid()} ")


def test_a_child_of_the_holder_writes_under_its_lock(tmp_path):
    with results_folder_lock(tmp_path):
        child = subprocess.run([sys.executable, "-c", (
            "from pathlib import Path; from sqs_cosim.results_lock import results_folder_lock\n"
            f"with results_folder_lock(Path({str(tmp_path)!r})):\n    print('in')\n")],
            capture_output=True, text=True, timeout=60)
    assert child.returncode == 0 and child.stdout.strip() == "in", child.stderr


@pytest.mark.processes
def test_a_second_run_into_a_running_runs_folder_is_refused_and_the_first_keeps_its_results(tmp_path):
    out = tmp_path / "run"
    first = subprocess.Popen(PYTHON + ["run", "--in-process", "--realtime", "1", "--duration", "30", "--no-plots",
                                       "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_file(out / "summary.json", 60, first)
        while result_rows(out / "result.csv") < 20:
            assert first.poll() is None
            time.sleep(0.05)
        second = subprocess.run(PYTHON + ["run", "--in-process", "--duration", "2", "--no-plots", "--out", str(out)],
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 2 and "Traceback" not in second.stderr
        assert second.stderr.strip().startswith(f"sqs-cosim: error: --out {out} is being written by process "
                                                f"{first.pid} (")
        lockstep = subprocess.run(PYTHON + ["run", "--duration", "2", "--no-plots", "--out", str(out)],
                                  capture_output=True, text=True, timeout=120)
        assert lockstep.returncode == 2 and f"is being written by process {first.pid}" in lockstep.stderr
        sweep_file = tmp_path / "sweep.toml"
        sweep_file.write_text(SWEEP)
        sweep = subprocess.run(PYTHON + ["sweep", str(sweep_file), "--workers", "1", "--out", str(out)],
                               capture_output=True, text=True, timeout=120)
        assert sweep.returncode == 2 and f"is being written by process {first.pid}" in sweep.stderr
        paper = subprocess.run(PYTHON + ["paper", "--duration", "2", "--out", str(out)],
                               capture_output=True, text=True, timeout=120)
        assert paper.returncode == 2 and f"is being written by process {first.pid}" in paper.stderr
        first.send_signal(signal.SIGINT)
        _, stderr = first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "in-process" and summary["duration_s"] == 30.0  # the first run's, untouched
    rows = read_result(out / "result.csv")
    assert len(rows["time"]) == summary["steps"] >= 20
    assert list(rows["time"]) == sorted(rows["time"])  # one writer's rows, in order
    assert not (out / "cases.csv").exists()
