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

CHUNK_BYTES = 1 << 16  # at most one pipe buffer of rows per burst


def write_rows(source, path: str, n_columns: int) -> int:
    """Copy the header line, then format fixed-size float64 records until end of input.

    Whatever has arrived is formatted and written in one go, then flushed: one write call
    per burst of rows rather than per row, and the file never lags what was received by
    more than the burst being formatted."""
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


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    path, n_columns = argv[0], int(argv[1])
    write_rows(sys.stdin.buffer, path, n_columns)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
