"""`--tlog-time sim`: the tlog's records stamped with the simulated time each carries, so that
pymavlink reads a lockstep run back as long as it simulated (issue #23: a 5 s lockstep run was
"0:01" to mavsummarize, whose stamps were the wall clock's)."""

from __future__ import annotations

import subprocess
import sys

import pytest
from mavlink_tools import PYTHON
from pymavlink import mavutil


def _records(tlog):
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    out = []
    while (message := log.recv_msg()) is not None:
        out.append(message)
    return out


@pytest.mark.processes
def test_a_lockstep_runs_tlog_reads_back_with_the_sim_time_of_each_record(tmp_path):
    tlog = tmp_path / "link.tlog"
    run = subprocess.run(PYTHON + ["run", "--duration", "2", "--tlog", str(tlog), "--tlog-time", "sim", "--no-plots",
                                   "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    records = _records(tlog)
    timed = [m for m in records if m.get_type() in ("ODOMETRY", "HIL_ACTUATOR_CONTROLS")]
    assert len(timed) >= 400  # 200 states and their setpoints, each stamped with its own time_usec
    for message in timed:
        assert message._timestamp == message.time_usec * 1.0e-6, message.get_type()  # as pymavlink reads the stamp
    assert timed[-1]._timestamp == pytest.approx(1.99, abs=1e-9) and timed[0]._timestamp == 0.0
    last = 0.0
    for message in records:  # the untimed (HEARTBEAT) carry the last time written before them
        if message.get_type() in ("ODOMETRY", "HIL_ACTUATOR_CONTROLS"):
            last = message.time_usec * 1.0e-6
        elif message.get_type() == "HEARTBEAT":
            assert message._timestamp == last
    # mavsummarize's arithmetic: the log spans the simulated 2 s, not the second or so it took
    assert records[-1]._timestamp - records[0]._timestamp == pytest.approx(1.99, abs=0.011)


@pytest.mark.processes
def test_the_wall_clock_stays_the_default_and_tlog_time_needs_a_tlog(tmp_path):
    run = subprocess.run(PYTHON + ["run", "--duration", "1", "--tlog-time", "sim", "--no-plots",
                                   "--out", str(tmp_path / "none")], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and run.stderr.strip().endswith("--tlog-time sim has no tlog to stamp: add --tlog FILE")
    assert not (tmp_path / "none").exists()
    refused = subprocess.run(PYTHON + ["run", "--in-process", "--tlog-time", "sim", "--duration", "1", "--no-plots",
                                       "--out", str(tmp_path / "in")], capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and "--tlog-time has no effect with --in-process" in refused.stderr
    import time

    before = time.time()
    tlog = tmp_path / "wall.tlog"
    run = subprocess.run(PYTHON + ["run", "--duration", "1", "--tlog", str(tlog), "--no-plots",
                                   "--out", str(tmp_path / "wall")], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    stamps = [m._timestamp for m in _records(tlog)]
    assert before <= stamps[0] <= stamps[-1] <= time.time()


def test_the_sim_stamp_of_records_with_their_own_time_and_without(tmp_path):
    from pymavlink.dialects.v20 import common as mavlink2

    from sqs_cosim.bridge.tlog import TlogWriter

    mav = mavlink2.MAVLink(None, 1, 1)
    writer = TlogWriter(tmp_path / "x.tlog", "sim")
    writer.write(mav.heartbeat_encode(12, 3, 81, 19, 3).pack(mav))          # nothing yet: 0
    writer.write(mav.attitude_encode(1500, 0, 0, 0, 0, 0, 0).pack(mav))      # time_boot_ms: 1.5 s
    writer.write(mav.heartbeat_encode(12, 3, 81, 19, 3).pack(mav))          # the last time: 1.5 s
    writer.write(mav.hil_actuator_controls_encode(2_000_001, [0.0] * 16, 0, 0).pack(mav))
    writer.close()
    assert [m._timestamp for m in _records(tmp_path / "x.tlog")] == [0.0, 1.5, 1.5, 2_000_001 * 1.0e-6]
    assert sys.modules["sqs_cosim.bridge.tlog"].TIME_BASES == ("wall", "sim")
