"""The result.csv writer process: rows arrive as raw float64 records on stdin and leave as
CSV lines, flushed to the file as soon as they are formatted.

Formatting floats as their shortest exact decimal costs more than a whole plant step, so a
second process does it, in parallel on another core, while the run goes on. It also makes
the file outlive the run: the writer ignores SIGINT and SIGTERM (a Ctrl-C reaches the whole
process group) and stops only at end of input, so every row the run sent is on disk even if
the run itself is killed.

A run that closes its recorder sends END_RECORD last. Input that ends without it means the run
died without a word (a crash inside the plant FMU, SIGKILL): with SUMMARY given, the writer
then records that in the run's summary.json, unless the run, or whoever watched it, already
wrote how it ended (`summary.mark_ended_early`).

    python -m sqs_cosim.cosim.csv_writer PATH N_COLUMNS [SUMMARY]   (first stdin line: the header)
"""

from __future__ import annotations

import signal
import struct
import sys
import time

CHUNK_BYTES = 1 << 20  # at most this much of the pipe per burst
BURST_PAUSE_S = 0.002  # a 100 Hz run sends about 50 rows in it: far below the pipe's capacity
END_BYTE = b"\xff"      # END_RECORD is a record of these: a NaN time, which no row has


def end_record(n_columns: int) -> bytes:
    """What a run sends after its last row, when it closes its recorder."""
    return END_BYTE * (8 * n_columns)


def write_rows(source, path: str, n_columns: int) -> tuple[int, bool]:
    """Copy the header line, then format fixed-size float64 records until end of input.

    Whatever has arrived is formatted and written in one go, then flushed; then the writer
    pauses for BURST_PAUSE_S, so that rows gather in the pipe and it wakes once per burst,
    not once per row (a wake-up costs both processes more than formatting a row). The file
    lags the run by at most a pause and a burst, and rows in the pipe outlive the run.
    Returns the rows written and whether the run sent END_RECORD."""
    record = struct.Struct(f"<{n_columns}d")
    end = end_record(n_columns)
    with open(path, "w", encoding="utf-8", newline="") as out:
        out.write(source.readline().decode("utf-8"))
        out.flush()
        rows = 0
        pending = b""
        while True:
            chunk = source.read1(CHUNK_BYTES)
            if not chunk:
                return rows, False  # end of input (a partial record left means the sender died mid-write)
            data = pending + chunk
            whole = len(data) - len(data) % record.size
            ended = whole >= record.size and data[whole - record.size:whole] == end
            if ended:
                whole -= record.size
            if whole:
                lines = [",".join(map(repr, values)) for values in record.iter_unpack(data[:whole])]
                out.write("\n".join(lines) + "\n")
                out.flush()
                rows += len(lines)
            if ended:
                return rows, True
            pending = data[whole:]
            time.sleep(BURST_PAUSE_S)


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    path, n_columns = argv[0], int(argv[1])
    _, ended = write_rows(sys.stdin.buffer, path, n_columns)
    if not ended and len(argv) > 2:
        from pathlib import Path

        from .summary import ENDED_EARLY, mark_ended_early

        mark_ended_early(Path(argv[2]), ENDED_EARLY)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
