"""A sweep's results: cases.csv (one row per case, appended as each finishes so that an
interrupted sweep keeps what it did, and put in the sweep's order at the end) and sweep.json.

cases.csv's columns: `case` (the id), one column per swept key named by the key, then the
summary's figures (`task.FIGURES`). Floats are written with repr, so the file holds each
figure exactly; a list value (an initial error) as JSON; booleans as true / false.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any, Sequence

from ..cosim.summary import write_summary
from ..errors import ConfigError
from .task import FIGURES

CASES_FILE = "cases.csv"
SWEEP_FILE = "sweep.json"
MAX_CASES_FILE_BYTES = 256 << 20  # about 0.4 KB a case: 600 000 cases, six times --max-cases


def cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)


def parse_cell(text: str) -> Any:
    """A cell back as a value: numbers, booleans, JSON lists; anything else stays text."""
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        pass
    if text.startswith("["):
        try:
            return json.loads(text)
        except ValueError:
            pass
    return text


def columns_for(keys: Sequence[str]) -> list[str]:
    return ["case", *keys, *FIGURES]


class CasesTable:
    """cases.csv of one results folder."""

    def __init__(self, out_dir: Path, keys: Sequence[str]) -> None:
        self.path = out_dir / CASES_FILE
        self.columns = columns_for(keys)
        self.rows: dict[str, dict[str, str]] = {}  # case id -> row, as in the file

    def open(self, resume: bool) -> set[str]:
        """Read the rows already there (with resume: the ids to skip). Without resume an
        existing cases.csv is refused rather than overwritten: it may hold hours of work. A
        file that cannot be this sweep's table is refused in one line and left as it is; an
        empty one holds nothing done; a last row cut short (the client killed mid-write) is not
        done, so its case runs again."""
        if not self.path.exists():
            return set()
        if not self.path.is_file():
            raise ConfigError(f"{self.path} is not a file: a sweep's table is one; choose another --out")
        if not resume:
            raise ConfigError(f"{self.path} exists: pass --resume to continue that sweep, or choose another --out")
        if self.path.stat().st_size > MAX_CASES_FILE_BYTES:
            raise ConfigError(f"{self.path} is larger than {MAX_CASES_FILE_BYTES >> 20} MB: not a sweep's table; "
                              "choose another --out")
        data = self.path.read_bytes()
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{self.path} is not UTF-8 text (byte {exc.start}): not a sweep's table; "
                              "choose another --out") from None
        if not text.strip():
            return set()
        reader = csv.DictReader(text.splitlines(keepends=True))
        if reader.fieldnames != self.columns:
            raise ConfigError(f"{self.path} has other columns than this sweep's (another sweep wrote it); "
                              "choose another --out")
        try:
            rows = list(reader)
        except csv.Error as exc:
            raise ConfigError(f"{self.path} is not a well-formed table ({exc}); choose another --out") from None
        cut_short = bool(rows) and not text.endswith("\n")
        if cut_short:
            rows.pop()  # its case was not recorded whole
        for row in rows:
            if None in row or None in row.values():  # too many or too few cells: not a row of ours
                raise ConfigError(f"{self.path}: the row of case {row.get('case')!r} has {len(row)} cells where "
                                  f"this sweep's have {len(self.columns)}; choose another --out")
            self.rows[row["case"]] = row
        if cut_short:  # rows are appended from here: none may glue onto the cut one
            self.rewrite_in_order(list(self.rows))
        return set(self.rows)

    def add(self, case_id: str, values: Sequence[tuple[str, Any]], figures: dict[str, Any]) -> None:
        """Append the case's row now (a crash of the client keeps every finished case)."""
        row = {"case": case_id, **{key: cell(value) for key, value in values},
               **{name: cell(figures.get(name)) for name in FIGURES}}
        new_file = not self.path.is_file()
        with open(self.path, "a", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=self.columns)
            if new_file:
                writer.writeheader()
            writer.writerow(row)
        self.rows[case_id] = row

    def rewrite_in_order(self, case_ids: Sequence[str]) -> None:
        """The file again with its rows in the sweep's order (rows of cases the sweep no
        longer has, from an earlier run of an edited sweep file, last), atomically."""
        order = [i for i in case_ids if i in self.rows] + [i for i in self.rows if i not in set(case_ids)]
        tmp = self.path.with_suffix(".csv.tmp")
        try:
            with open(tmp, "w", newline="", encoding="utf-8") as handle:
                writer = csv.DictWriter(handle, fieldnames=self.columns)
                writer.writeheader()
                writer.writerows(self.rows[i] for i in order)
            os.replace(tmp, self.path)
        except BaseException:  # a full disk: the table as it was, and no temporary file
            tmp.unlink(missing_ok=True)
            raise


def read_cases(path: Path) -> list[dict[str, Any]]:
    """cases.csv as a list of rows of values (for plots, tests and users' scripts)."""
    with open(path, newline="", encoding="utf-8") as handle:
        return [{key: (text if key in ("case", "reason") else parse_cell(text)) for key, text in row.items()}
                for row in csv.DictReader(handle)]


def write_sweep_json(out_dir: Path, record: dict[str, Any]) -> None:
    write_summary(out_dir / SWEEP_FILE, record)


def finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
