"""summary.json: written as "incomplete" when a run starts and rewritten when it ends, so
a run that dies leaves `complete: false` and, where the process could still say it, why.

A run that dies without a word (a crash inside the plant FMU, SIGKILL) cannot rewrite its
summary; the result writer, a process of its own, outlives it and says so
(`mark_ended_early`, from `csv_writer`). The writes take turns under a lock on the results
folder, so such a mark never overwrites an outcome that another process (the launcher of a
MAVLink run, which knows the signal) writes at the same moment, nor the reverse.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
from pathlib import Path
from typing import Any, Iterator

RUNNING = "running"  # the reason of a run that has not said how it ended
ENDED_EARLY = ("the run's process ended before it finished, without a word (killed, or crashed in native "
               "code such as the plant FMU); result.csv holds every step up to then")


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return _jsonable(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN/inf
    return value


@contextlib.contextmanager
def _folder_lock(path: Path) -> Iterator[None]:
    """An exclusive advisory lock on the summary's folder (no lock file left in it); a no-op
    where flock or directory handles are not available."""
    try:
        import fcntl

        handle = os.open(path.parent, os.O_RDONLY)
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield
    finally:
        os.close(handle)  # releases the lock


def _write(path: Path, summary: dict[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    try:
        tmp.write_text(json.dumps(_jsonable(summary), indent=2) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:  # a full disk: no half-written temporary file stays behind
        tmp.unlink(missing_ok=True)
        raise


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    """Write atomically: a reader never sees half a file."""
    with _folder_lock(path):
        _write(path, summary)


def mark_ended_early(path: Path, reason: str) -> bool:
    """If the summary at `path` still says the run is running, record that it ended with
    `reason` (incomplete); True if it did. An outcome already written is left as it is."""
    with _folder_lock(path):
        try:
            summary = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False
        if not isinstance(summary, dict) or summary.get("reason") != RUNNING:
            return False
        summary["complete"] = False
        summary["reason"] = reason
        _write(path, summary)
        return True


RESERVE_NAME = ".sqs-cosim.reserve"
RESERVE_BYTES = 256 << 10  # several times the largest summary.json (about 10 KB)
_DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


@contextlib.contextmanager
def disk_reserve(folder: Path) -> Iterator[Path]:
    """A few hundred KB held in the results folder for the run's last summary: a run that fills
    the disk (result.csv, a tlog) gives them back to say how it ended, rather than leave a
    summary saying "running". Removed when the block ends."""
    path = Path(folder) / RESERVE_NAME
    try:
        path.write_bytes(bytes(RESERVE_BYTES))  # real blocks, not a sparse file
    except OSError:
        path.unlink(missing_ok=True)  # no room even now: the first summary write will say so
    try:
        yield path
    finally:
        path.unlink(missing_ok=True)


def write_final_summary(path: Path, summary: dict[str, Any], reserve: Path) -> None:
    """`write_summary`; on a full disk, again after giving back `reserve` (`disk_reserve`)."""
    try:
        write_summary(path, summary)
    except OSError as exc:
        if exc.errno not in _DISK_FULL or not reserve.exists():
            raise
        reserve.unlink()
        write_summary(path, summary)
