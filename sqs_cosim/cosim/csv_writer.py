"""The result.csv writer process: rows arrive as raw float64 records on stdin and leave as
CSV lines, flushed to the file as soon as they are formatted.

Formatting floats as their shortest exact decimal costs more than a whole plant step, so a
second process does it, in parallel on another core, while the run goes on. It also makes
the file outlive the run: the writer ignores SIGINT and SIGTERM (a Ctrl-C reaches the whole
process group) and stops only at end of input, so every row the run sent is on disk even if
the run itself is killed.

    python -m sqs_cosim.cosim.csv_writer PATH N_COLUMNS   (first stdin line: the header)
"""

from __future__ import annotations

import signal
import struct
import sys
import time

CHUNK_BYTES = 1 << 20  # at most this much of the pipe per burst
BURST_PAUSE_S = 0.002  # a 100 Hz run sends about 50 rows in it: far below the pipe's capacity


def write_rows(source, path: str, n_columns: int) -> int:
    """Copy the header line, then format fixed-size float64 records until end of input.

    Whatever has arrived is formatted and written in one go, then flushed; then the writer
    pauses for BURST_PAUSE_S, so that rows gather in the pipe and it wakes once per burst,
    not once per row (a wake-up costs both processes more than formatting a row). The file
    lags the run by at most a pause and a burst, and rows in the pipe outlive the run."""
    record = struct.Struct(f"<{n_columns}d")
    with open(path, "w", encoding="utf-8", newline="") as out:
        out.write(source.readline().decode("utf-8"))
        out.flush()
        rows = 0
        pending = b""
        while True:
            chunk = source.read1(CHUNK_BYTES)
            if not chunk:
                return rows  # end of input (a partial record left means the sender died mid-write)
            data = pending + chunk
            whole = len(data) - len(data) % record.size
            if whole:
                lines = [",".join(map(repr, values)) for values in record.iter_unpack(data[:whole])]
                out.write("\n".join(lines) + "\n")
                out.flush()
                rows += len(lines)
            pending = data[whole:]
            time.sleep(BURST_PAUSE_S)


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    path, n_columns = argv[0], int(argv[1])
    write_rows(sys.stdin.buffer, path, n_columns)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
