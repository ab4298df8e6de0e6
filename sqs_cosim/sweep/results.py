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
        existing cases.csv is refused rather than overwritten: it may hold hours of work."""
        if not self.path.is_file():
            return set()
        if not resume:
            raise ConfigError(f"{self.path} exists: pass --resume to continue that sweep, or choose another --out")
        with open(self.path, newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            if reader.fieldnames != self.columns:
                raise ConfigError(f"{self.path} has other columns than this sweep's (another sweep wrote it); "
                                  "choose another --out")
            for row in reader:
                self.rows[row["case"]] = row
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
        with open(tmp, "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=self.columns)
            writer.writeheader()
            writer.writerows(self.rows[i] for i in order)
        os.replace(tmp, self.path)


def read_cases(path: Path) -> list[dict[str, Any]]:
    """cases.csv as a list of rows of values (for plots, tests and users' scripts)."""
    with open(path, newline="", encoding="utf-8") as handle:
        return [{key: (text if key in ("case", "reason") else parse_cell(text)) for key, text in row.items()}
                for row in csv.DictReader(handle)]


def write_sweep_json(out_dir: Path, record: dict[str, Any]) -> None:
    write_summary(out_dir / SWEEP_FILE, record)


def finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
