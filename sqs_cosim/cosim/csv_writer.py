"""The result.csv writer process: rows arrive as raw float64 records on stdin and leave as
CSV lines, each flushed to the file as it is formatted.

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


def write_rows(source, path: str, n_columns: int) -> int:
    """Copy the header line, then format fixed-size float64 records until end of input."""
    record = struct.Struct(f"<{n_columns}d")
    with open(path, "w", encoding="utf-8", newline="", buffering=1) as out:
        out.write(source.readline().decode("utf-8"))
        rows = 0
        while True:
            data = source.read(record.size)
            if len(data) < record.size:
                return rows  # end of input (a partial record means the sender died mid-write)
            out.write(",".join(map(repr, record.unpack(data))) + "\n")
            rows += 1


def main(argv: list[str]) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    path, n_columns = argv[0], int(argv[1])
    write_rows(sys.stdin.buffer, path, n_columns)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
