"""A results folder has one writer: a run or a sweep holds an exclusive lock on it from before it
writes anything until it ends, and a second writer is refused in one line naming the holder.

The lock is an flock on `.sqs-cosim.lock` in the folder, which holds the holder's process id
and command line. The kernel drops it when the holder's process ends, however it ends, so a
killed run never leaves the folder locked. A process whose parent holds the lock writes under
it: the plant process of a MAVLink run, started by the launcher that locked the folder.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import sys
from pathlib import Path
from typing import Iterator

from .errors import ConfigError

LOCK_NAME = ".sqs-cosim.lock"


def _holder(text: str) -> tuple[int | None, str]:
    pid, _, command = text.strip().partition(" ")
    return (int(pid) if pid.isdigit() else None), command


@contextlib.contextmanager
def results_folder_lock(folder: Path, flag: str = "--out") -> Iterator[None]:
    """Hold `folder`'s lock within the block (the folder exists); a ConfigError, before anything
    is written, while another process holds it, unless that process is this one's parent."""
    path = Path(folder) / LOCK_NAME
    try:
        handle = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise ConfigError(f"{flag} {folder}: cannot open its lock file {LOCK_NAME}: {exc.strerror}") from None
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid, command = _holder(os.pread(handle, 4096, 0).decode("utf-8", "replace"))
            if pid is None or pid != os.getppid():
                who = f"process {pid}" if pid is not None else "another process"
                raise ConfigError(f"{flag} {folder} is being written by {who} ({command or 'unknown command'}); "
                                  "give another folder, or wait until that run ends") from None
            yield  # our parent's lock covers us
            return
        os.ftruncate(handle, 0)
        os.pwrite(handle, f"{os.getpid()} {' '.join(sys.argv)}\n".encode(), 0)
        yield
    finally:
        os.close(handle)  # releases the lock
