"""result.csv, written row by row as the run goes, so that a crash, Ctrl-C, SIGTERM or even
SIGKILL of the run leaves every completed step on disk.

Values are written as the shortest decimal that reads back to the same float64 (Python's
repr), so two runs can be compared bit for bit. The formatting happens in a writer process
(`csv_writer`): this side only hands each row over a pipe as raw float64 bytes.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from ..cpu_affinity import move_process
from ..errors import RecorderError
from .csv_writer import end_record

WRITER_TIMEOUT_S = 60.0


PIPE_BYTES = 1 << 20  # Linux's default limit for an unprivileged F_SETPIPE_SZ
_F_SETPIPE_SZ = 1031  # fcntl.F_SETPIPE_SZ (named in the fcntl module from Python 3.10 on Linux)


def _widen_pipe(fd: int) -> None:
    """A 1 MiB pipe (about 3000 rows) instead of 64 KiB: the run goes on while the writer is
    descheduled for a while, rather than blocking on a full pipe. Where the system refuses,
    the default pipe serves, only slower."""
    try:
        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", _F_SETPIPE_SZ), PIPE_BYTES)
    except OSError:
        pass


class CsvRecorder:
    def __init__(self, path: Path, columns: Sequence[str], writer_cpus: frozenset[int] | None = None,
                 summary_path: Path | None = None):
        """writer_cpus: the CPUs the writer process may use (None: wherever this process may);
        summary_path: the run's summary.json, which the writer marks if this process dies
        before it closes the recorder (`csv_writer`)."""
        self.path = Path(path)
        self.columns = tuple(columns)
        self.rows_written = 0
        summary = [str(summary_path)] if summary_path is not None else []
        self._writer = subprocess.Popen(
            [sys.executable, "-m", "sqs_cosim.cosim.csv_writer", str(self.path), str(len(self.columns)), *summary],
            stdin=subprocess.PIPE, stderr=subprocess.PIPE,
        )
        if writer_cpus is not None:  # before its first row: it is still importing
            move_process(self._writer.pid, writer_cpus)
        self._fd = self._writer.stdin.fileno()
        _widen_pipe(self._fd)
        self.failure: str | None = None  # set once the writer has failed (said once, kept)
        self._send((",".join(self.columns) + "\n").encode("utf-8"))

    def _send(self, data: bytes) -> None:
        try:
            while data:  # os.write may write less than asked to a full pipe
                data = data[os.write(self._fd, data):]
        except BrokenPipeError:
            raise self._failed("stopped") from None

    def _failed(self, how: str) -> RecorderError:
        """The error of a failed writer, with what it said; the first failure is kept."""
        if self.failure is None:
            self.failure = f"the result writer for {self.path} {how}: {self._writer_said()}"
        return RecorderError(self.failure)

    def _writer_said(self) -> str:
        """The last line the (ended or ending) writer wrote to stderr, or how it ended."""
        try:
            code = self._writer.wait(timeout=5)
        except subprocess.TimeoutExpired:
            return "no message (it is still running)"
        lines = (self._writer.stderr.read() or b"").decode("utf-8", "replace").strip().splitlines()
        if lines:
            return lines[-1]
        return f"killed by signal {-code}" if code < 0 else f"exit status {code}, no message"

    def write(self, values: Sequence[float]) -> None:
        row = np.asarray(values, dtype="<f8")  # no copy for a float64 array
        if row.shape != (len(self.columns),):
            raise ValueError(f"row has {row.size} values for {len(self.columns)} columns")
        self._send(row.tobytes())
        self.rows_written += 1

    def close(self) -> None:
        """Wait until every row is on disk. After a failure already reported, only clean up."""
        if self._writer.stdin.closed:
            return
        try:
            if self.failure is None:  # the run closed it: the writer has nothing to mark
                end = end_record(len(self.columns))
                while end:
                    end = end[os.write(self._fd, end):]
            self._writer.stdin.close()
        except BrokenPipeError:  # buffered bytes could not reach a dead writer
            pass
        if self.failure is not None:
            self._writer.wait()
            return
        try:
            code = self._writer.wait(timeout=WRITER_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self._writer.kill()
            self._writer.wait()
            raise RecorderError(f"the result writer for {self.path} did not finish in {WRITER_TIMEOUT_S:g} s") from None
        if code != 0:
            raise self._failed(f"failed (exit {code})")
        self._writer.stderr.close()
