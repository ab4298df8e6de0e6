"""Where results go: a results folder (--out) or an output file (--tlog, a design file),
checked before a run starts, so that a path that cannot be written is one line at once and
not a traceback after the work."""

from __future__ import annotations

import os
from pathlib import Path

from .errors import ConfigError


def _check_creatable(path: Path, flag: str) -> None:
    """`path` does not exist: its nearest existing ancestor must be a writable folder."""
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigError(f"{flag} {path} lies under {ancestor}, which is a file: give a path in a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {path} cannot be created: {ancestor} is not writable")


def check_output_folder(path: Path, flag: str = "--out") -> None:
    """A ConfigError unless `path` is a writable folder or can be made one."""
    path = Path(path)
    if not path.exists():
        _check_creatable(path, flag)
    elif not path.is_dir():
        raise ConfigError(f"{flag} {path} is a file, not a folder: give a folder for the results")
    elif not os.access(path, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {path} is not writable: give a folder you can write to")


def make_output_folder(path: Path, flag: str = "--out") -> Path:
    """The folder `path`, created if need be; a ConfigError (not a traceback) if it cannot be."""
    check_output_folder(path, flag)
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{flag} {path} cannot be created: {exc.strerror}") from None
    return Path(path)


def check_output_file(path: Path, flag: str) -> None:
    """A ConfigError unless a file can be written at `path` (its folder is made when used).
    Where its folder exists, the file is made and removed again: permission bits do not tell
    a folder that takes no files (/proc, a read-only mount) from one that does."""
    path = Path(path)
    if not path.exists():
        _check_creatable(path, flag)
        if path.parent.is_dir():
            try:
                os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
                os.unlink(path)
            except OSError as exc:
                raise ConfigError(f"{flag} {path} cannot be written: {exc.strerror}") from None
    elif path.is_dir():
        raise ConfigError(f"{flag} {path} is a folder: give a file name")
    elif not os.access(path, os.W_OK):
        raise ConfigError(f"{flag} {path} is not writable")
