"""The master's parts on their own: integer time, the result writer, summary.json."""

import json
import math
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from sqs_cosim.cosim.recorder import CsvRecorder
from sqs_cosim.cosim.summary import ENDED_EARLY, RUNNING, mark_ended_early, write_summary
from sqs_cosim.cosim.timebase import Timebase
from sqs_cosim.errors import ConfigError


def test_integer_time_never_drifts_over_a_million_steps():
    tb = Timebase.from_seconds(0.001, 0.01)
    assert tb.decimation == 10
    assert tb.time_s(1_000_000) == 1000.0
    accumulated = 0.0
    for _ in range(1_000_000):
        accumulated += 0.001
    assert accumulated != 1000.0  # what t += dt would have given
    assert all(tb.time_s(k) == k / 1000 for k in range(0, 1_000_001, 997))


def test_timebase_refuses_periods_the_step_does_not_divide():
    with pytest.raises(ConfigError, match="controller period 10000 us is not a whole multiple of the plant step 3000 us"):
        Timebase.from_seconds(0.003, 0.01)
    with pytest.raises(ConfigError, match="'plant_step_s' = 1e-07 s must be a positive whole number of microseconds"):
        Timebase.from_seconds(1e-7, 0.01)
    assert Timebase.from_seconds(0.002, 0.01).steps_for(1.0) == 500


def test_recorder_writes_exact_decimals(tmp_path):
    rng = np.random.default_rng(5)
    rows = rng.normal(size=(200, 4)) * 10.0 ** rng.integers(-12, 12, size=(200, 4))
    recorder = CsvRecorder(tmp_path / "r.csv", ("a", "b", "c", "d"))
    for row in rows:
        recorder.write(row)
    recorder.close()
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == "a,b,c,d" and len(lines) == 201
    back = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    np.testing.assert_array_equal(back, rows)  # bit for bit
    with pytest.raises(ValueError, match="row has 3 values for 4 columns"):
        CsvRecorder(tmp_path / "s.csv", ("a", "b", "c", "d")).write([1.0, 2.0, 3.0])


@pytest.mark.processes  # a run in a process of its own, SIGKILLed
def test_rows_survive_a_sigkill_of_the_run(tmp_path):
    """Every row sent is written, and the writer marks the run's summary.json, which still
    said "running", as ended early."""
    summary = tmp_path / "summary.json"
    write_summary(summary, {"complete": False, "reason": RUNNING, "mode": "in-process"})
    script = textwrap.dedent(f"""
        import os, signal
        from sqs_cosim.cosim.recorder import CsvRecorder
        recorder = CsvRecorder({str(tmp_path / 'k.csv')!r}, ("i", "x"), summary_path={str(summary)!r})
        for i in range(1000):
            recorder.write([float(i), i / 7])
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    result = subprocess.run([sys.executable, "-c", script], timeout=60)
    assert result.returncode == -signal.SIGKILL
    csv = tmp_path / "k.csv"
    lines: list[str] = []
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:  # the writer drains its pipe after the run died
        lines = csv.read_text().splitlines() if csv.exists() else []
        if len(lines) == 1001:
            break
        time.sleep(0.05)
    assert len(lines) == 1001, "the writer did not finish the rows the killed run had sent"
    assert lines[-1] == f"999.0,{999 / 7!r}"
    while time.monotonic() < deadline and json.loads(summary.read_text())["reason"] == RUNNING:
        time.sleep(0.05)  # the writer marks it once its input has ended
    assert json.loads(summary.read_text()) == {"complete": False, "reason": ENDED_EARLY, "mode": "in-process"}


def test_a_closed_recorder_leaves_the_summary_to_the_run(tmp_path):
    """The run closed its recorder (END_RECORD sent): the writer does not touch summary.json;
    and a mark never replaces an outcome already written."""
    summary = tmp_path / "summary.json"
    write_summary(summary, {"complete": False, "reason": RUNNING})
    recorder = CsvRecorder(tmp_path / "r.csv", ("a",), summary_path=summary)
    for i in range(50):
        recorder.write([float(i)])
    recorder.close()
    assert (tmp_path / "r.csv").read_text().splitlines()[-1] == "49.0"  # every row, and no END row
    assert json.loads(summary.read_text())["reason"] == RUNNING
    write_summary(summary, {"complete": False, "reason": "interrupted (SIGINT)"})
    assert mark_ended_early(summary, ENDED_EARLY) is False
    assert json.loads(summary.read_text())["reason"] == "interrupted (SIGINT)"
    assert mark_ended_early(tmp_path / "absent.json", ENDED_EARLY) is False


def test_summary_is_json_with_nulls_for_non_finite(tmp_path):
    write_summary(tmp_path / "s.json", {"a": np.float64(1.5), "b": math.nan, "c": np.arange(3), "d": {"e": math.inf}})
    assert json.loads((tmp_path / "s.json").read_text()) == {"a": 1.5, "b": None, "c": [0, 1, 2], "d": {"e": None}}
    assert not (tmp_path / "s.json.tmp").exists()


def test_a_failing_writer_is_reported_with_its_reason(tmp_path):
    from sqs_cosim.errors import RecorderError

    recorder = CsvRecorder(tmp_path / "no_such_dir" / "r.csv", ("a",))  # the writer cannot open it
    with pytest.raises(RecorderError, match="result writer .* (stopped|failed).*No such file or directory"):
        for _ in range(100_000):  # until the pipe breaks (or close reports the exit)
            recorder.write([1.0])
        recorder.close()
