"""MAVLink in real time: the plant paced on wall time, the controller answering on its own;
the zero-thrust failsafe when setpoints go stale, recovery when they return, and a clean,
incomplete end when the controller is lost."""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest
from mavlink_tools import children_of, launched_run, start_controller, start_plant

from sqs_cosim.plots import read_result

pytestmark = [pytest.mark.slow, pytest.mark.processes]  # paced on the wall clock, two processes each


def _wait_rows(csv, rows: int, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        if csv.exists() and csv.read_text().count("\n") > rows:
            return
        assert time.monotonic() < deadline, f"{csv} did not reach {rows} rows"
        time.sleep(0.02)


# The failsafe judges a setpoint's age in simulated time. When a loaded machine deschedules
# the plant for more than a few periods, the pacer catches up by running the late periods
# back to back, faster than the controller can answer, and the failsafe rightly fires for a
# step or two (plant tlogs under load show 20-90 ms gaps followed by such bursts); a stalled
# controller does the same. So the tests that count failsafe events use a timeout well above
# such stalls (TIMEOUT_MS) and a pause well above the timeout: each event is then the pause.
TIMEOUT_MS = 250
PERIOD_MS = 10


def test_paused_controller_triggers_zero_thrust_and_tracking_recovers(tmp_path):
    out = tmp_path / "rt"
    with launched_run(out, "--realtime", "--duration", "7", "--timeout-ms", str(TIMEOUT_MS)) as (launcher, pids):
        _wait_rows(out / "result.csv", 150)  # 1.5 s in
        os.kill(pids["controller"], signal.SIGSTOP)
        time.sleep(1.0)
        os.kill(pids["controller"], signal.SIGCONT)
        stdout, stderr = launcher.communicate(timeout=60)
    assert launcher.returncode == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mode"] == "mavlink-realtime" and summary["complete"] is True and summary["steps"] == 700
    assert 0.9 < summary["real_time_factor"] < 1.1  # paced on the wall clock
    link = summary["link"]
    assert link["failsafe_events"] == 1, (out / "plant.log").read_text()
    expected = (1000 - TIMEOUT_MS) // PERIOD_MS  # the 1 s pause minus the timeout: 75 steps
    assert expected - 5 <= link["failsafe_steps"] <= expected + 13
    r = read_result(out / "result.csv")
    commands = np.stack([r[f"thruster_cmd_{k}"] for k in range(1, 9)], axis=1)
    zero = np.all(commands == 0.0, axis=1)
    # Neutral before the first setpoint (within the timeout, or it would be an event) ...
    first = int(np.argmax(~zero))
    assert 1 <= first <= TIMEOUT_MS // PERIOD_MS
    # ... then every zero-thrust row is a failsafe step, all in one contiguous stretch.
    stalled = np.flatnonzero(zero[first:]) + first
    assert stalled.size == link["failsafe_steps"]
    assert stalled.max() - stalled.min() + 1 == stalled.size
    error = np.sqrt(r["e_x"] ** 2 + r["e_y"] ** 2 + r["e_z"] ** 2)
    worst = error[stalled.max():].max()
    assert worst > 5 * error[:stalled.min()].max()  # the vehicle drifted while unpowered ...
    assert error[-1] < 0.3 * worst  # ... and tracking recovered once setpoints returned
    assert "failsafe at t =" in (out / "plant.log").read_text() and "control restored" in (out / "plant.log").read_text()


def test_killed_controller_ends_the_run_incomplete_and_the_launcher_says_why(tmp_path):
    out = tmp_path / "killed"
    with launched_run(out, "--realtime", "--duration", "60") as (launcher, pids):
        _wait_rows(out / "result.csv", 100)
        os.kill(pids["controller"], signal.SIGKILL)
        _, stderr = launcher.communicate(timeout=60)
    assert launcher.returncode == 1
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "controller process died (killed by SIGKILL)" in lines[0], stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and "controller process died" in summary["reason"]
    rows = read_result(out / "result.csv")["time"].size
    assert rows == summary["steps"] >= 100  # everything computed is on disk
    assert not children_of(launcher.pid)


def test_plant_alone_ends_cleanly_after_a_long_loss(tmp_path, procs):
    plant, port = start_plant(procs, tmp_path / "lost", "--realtime", "--duration", "60", "--loss-s", "0.5",
                              "--timeout-ms", str(TIMEOUT_MS))
    controller = start_controller(procs, port, tmp_path / "controller.log", "--realtime", "--duration", "60")
    _wait_rows(tmp_path / "lost" / "result.csv", 50)
    controller.send_signal(signal.SIGSTOP)
    try:
        assert plant.wait(30) == 1
    finally:
        controller.send_signal(signal.SIGCONT)
    summary = json.loads((tmp_path / "lost" / "summary.json").read_text())
    assert summary["complete"] is False and summary["reason"].startswith("link lost: no fresh setpoint for")
    # One event, from the timeout until 0.5 s after the last fresh step: 50 steps.
    assert summary["link"]["failsafe_events"] == 1 and summary["link"]["failsafe_steps"] >= 45
    rows = read_result(tmp_path / "lost" / "result.csv")
    assert rows["time"].size == summary["steps"]
    # The controller hears the vehicle's end of run and leaves on its own.
    assert controller.wait(15) == 0
