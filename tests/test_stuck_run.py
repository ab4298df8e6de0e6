"""A run whose plant FMU hangs in doStep still ends on Ctrl-C or SIGTERM: no Python code runs in
the loop's thread again, so a guard thread that saw the signal arrive finishes the results
folder (result.csv flushed, summary.json incomplete with the reason) and ends the process,
STUCK_GRACE_S after the signal. In process, and through the launcher of a MAVLink run, whose
plant process is the one stuck. The FMU is ours, made to sleep forever from t = 1 s on."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import HANG_VARIABLE
from mavlink_tools import children_of, result_rows

from sqs_cosim.cosim.stop_signals import STUCK_GRACE_S
from sqs_cosim.plots import read_result

pytestmark = pytest.mark.processes

START_LIMIT_S = 60.0  # the run reaches t = 1 s (design, launch) within this
END_LIMIT_S = STUCK_GRACE_S + 30.0  # and ends within this of the signal
HUNG_STEPS = 100  # t = 1 s at 100 Hz: the periods before the hung doStep


def _start(hanging_fmu, out, *flags):
    return subprocess.Popen([sys.executable, "-m", "sqs_cosim", "run", "--fmu", str(hanging_fmu), "--duration", "5",
                             "--no-plots", "--out", str(out), *flags],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=os.environ | {HANG_VARIABLE: "1"})


def _wait_for_rows(run: subprocess.Popen, csv, rows: int) -> None:
    deadline = time.monotonic() + START_LIMIT_S
    while result_rows(csv) < rows:
        assert run.poll() is None, run.communicate()[1]
        assert time.monotonic() < deadline, f"{csv} did not reach {rows} rows"
        time.sleep(0.05)
    time.sleep(0.5)  # and the loop is inside the hung doStep by now


def _stop_and_collect(run: subprocess.Popen, signum: int, group: bool) -> tuple[str, str, float]:
    sent = time.monotonic()
    if group:
        os.killpg(run.pid, signum)  # as a terminal's Ctrl-C reaches the whole foreground group
    else:
        run.send_signal(signum)
    try:
        stdout, stderr = run.communicate(timeout=END_LIMIT_S)
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait(10)
    return stdout, stderr, time.monotonic() - sent


def _assert_finished_incomplete(out, stderr: str, reason: str) -> None:
    lines = stderr.strip().splitlines()
    assert lines[-1] == (f"sqs-cosim: error: run incomplete: {reason}; the steps up to then are in "
                         f"{out / 'result.csv'}"), stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["reason"] == reason
    assert summary["steps"] == HUNG_STEPS
    assert read_result(out / "result.csv")["time"].size == HUNG_STEPS  # every computed row on disk
    assert 0.0 < summary["rms_position_error_m"] < 0.01  # the figures of the periods that ran


@pytest.mark.parametrize("signum, name", [(signal.SIGINT, "interrupted (SIGINT)"),
                                          (signal.SIGTERM, "terminated (SIGTERM)")])
def test_an_in_process_run_stuck_in_its_fmu_ends_on_a_signal(hanging_fmu, tmp_path, signum, name):
    out = tmp_path / "run"
    run = _start(hanging_fmu, out, "--in-process")
    _wait_for_rows(run, out / "result.csv", HUNG_STEPS)
    _, stderr, took_s = _stop_and_collect(run, signum, group=False)
    assert run.returncode == 1
    assert STUCK_GRACE_S <= took_s < END_LIMIT_S  # it waited for the loop to answer, first
    _assert_finished_incomplete(out, stderr, f"{name}, with the plant inside a call that did not return for "
                                             f"{STUCK_GRACE_S:g} s (a hung FMU doStep?)")


def test_a_mavlink_run_stuck_in_its_fmu_ends_on_ctrl_c(hanging_fmu, tmp_path):
    out = tmp_path / "run"
    run = _start(hanging_fmu, out)
    _wait_for_rows(run, out / "result.csv", HUNG_STEPS)
    _, stderr, _ = _stop_and_collect(run, signal.SIGINT, group=True)
    assert run.returncode == 1
    # The plant gets the group's SIGINT and, at once, the launcher's SIGTERM as it stops it; the
    # two can reach two of its threads, so either may be the first one its guard sees.
    summary = json.loads((out / "summary.json").read_text())
    first = "terminated (SIGTERM)" if summary["reason"].startswith("terminated") else "interrupted (SIGINT)"
    _assert_finished_incomplete(out, stderr, f"{first}, with the plant inside a call that did not "
                                             f"return for {STUCK_GRACE_S:g} s (a hung FMU doStep?)")
    assert not children_of(run.pid)
