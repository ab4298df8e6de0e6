"""Archives from other people (FMUs, SSP packages), opened and extracted in this one place.

An FMU or an `.ssp` is a zip whose member names and sizes its author chose. Before anything is
read or written, the archive's directory is checked (`checked_members`): every member a plain
file or folder whose path stays inside the extraction folder (no absolute path, drive letter,
backslash, `..`, NUL or over-long name; no symbolic link or device), no name twice, and the
member count, the total unpacked size and the size of the description file (modelDescription.xml,
SystemStructure.ssd) within `ArchiveLimits`. Python's zipfile never inflates a member past the
size the directory states, so checking the directory bounds what extraction writes and what a
read holds in memory. A refused or failed extraction removes what it wrote.

The limits are generous for real FMUs and can be raised through the environment (read once,
by `ArchiveLimits.from_environment`): SQS_COSIM_MAX_UNPACKED_MB, SQS_COSIM_MAX_MEMBERS and
SQS_COSIM_MAX_DESCRIPTION_MB (docs/swapping-fmus.md#archives-from-other-people).
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import stat
import zipfile
from pathlib import Path

from ..errors import ArchiveError

MIB = 1 << 20
_ENVIRONMENT = {"max_unpacked_bytes": ("SQS_COSIM_MAX_UNPACKED_MB", MIB),
                "max_members": ("SQS_COSIM_MAX_MEMBERS", 1),
                "max_description_bytes": ("SQS_COSIM_MAX_DESCRIPTION_MB", MIB)}
_NAME_BYTES = 255    # a path component, as on Linux file systems
_PATH_BYTES = 4096   # a whole member path (PATH_MAX)
_COPY_CHUNK = MIB


@dataclasses.dataclass(frozen=True)
class ArchiveLimits:
    """What one archive may hold: members, bytes once unpacked, bytes of its description file."""

    max_unpacked_bytes: int = 2048 * MIB
    max_members: int = 20_000
    max_description_bytes: int = 128 * MIB

    @classmethod
    def from_environment(cls, environ=os.environ) -> "ArchiveLimits":
        values = {}
        for field, (variable, unit) in _ENVIRONMENT.items():
            text = environ.get(variable)
            if text is None:
                continue
            try:
                number = int(text)
            except ValueError:
                number = 0
            if number <= 0:
                raise ArchiveError(f"{variable} must be a positive whole number, got {text!r}")
            values[field] = number * unit
        return cls(**values)

    def raise_hint(self, field: str) -> str:
        variable, unit = _ENVIRONMENT[field]
        return f"set {variable} above {getattr(self, field) // unit} to allow more"


def _name_problem(info: zipfile.ZipInfo) -> str | None:
    name = info.filename
    parts = name.rstrip("/").split("/")
    if "\0" in name:
        return "a NUL byte in its name"
    if "\\" in name:
        return "a backslash in its name (not a portable zip path)"
    if name.startswith("/") or re.match(r"[A-Za-z]:", name):
        return "an absolute path"
    if ".." in parts:
        return "a '..' in its path"
    if len(name.encode()) > _PATH_BYTES or any(len(p.encode()) > _NAME_BYTES for p in parts):
        return "a name too long for a file system"
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_IFMT(mode) and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        return "a special file (not a plain file or folder)"
    return None


def _parts(name: str) -> tuple[str, ...]:
    return tuple(p for p in name.split("/") if p not in ("", "."))


def checked_members(archive: zipfile.ZipFile, label: str, limits: ArchiveLimits,
                    description: str | None = None) -> list[zipfile.ZipInfo]:
    """The archive's members, or an ArchiveError naming the first that is unsafe or over a
    limit. `description`: the member that `read_member` will hold in memory (its own limit)."""
    members = archive.infolist()
    if len(members) > limits.max_members:
        raise ArchiveError(f"{label} has {len(members)} members, more than {limits.max_members} "
                           f"({limits.raise_hint('max_members')})")
    seen = set()
    total = 0
    for info in members:
        problem = _name_problem(info)
        if problem is not None:
            raise ArchiveError(f"{label}: member {info.filename!r} has {problem}: refused")
        key = _parts(info.filename)
        if key in seen and not info.is_dir():
            raise ArchiveError(f"{label}: member {info.filename!r} is in the archive twice: refused")
        seen.add(key)
        total += info.file_size
        if total > limits.max_unpacked_bytes:
            raise ArchiveError(f"{label} unpacks to more than {limits.max_unpacked_bytes // MIB} MB "
                               f"({limits.raise_hint('max_unpacked_bytes')})")
        if description is not None and info.filename == description and info.file_size > limits.max_description_bytes:
            raise ArchiveError(f"{label}: {description} is {info.file_size // MIB} MB unpacked, more than "
                               f"{limits.max_description_bytes // MIB} MB "
                               f"({limits.raise_hint('max_description_bytes')})")
    return members


def open_archive(path: Path, label: str, limits: ArchiveLimits, description: str | None = None) -> zipfile.ZipFile:
    """The zip at `path`, its directory checked (`checked_members`); the caller closes it."""
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ArchiveError(f"cannot open {label}: {exc}") from None
    try:
        checked_members(archive, label, limits, description)
    except BaseException:
        archive.close()
        raise
    return archive


def check_archive_file(path: Path, label: str, description: str | None = None,
                       limits: ArchiveLimits | None = None) -> None:
    """`checked_members` of the zip at `path`, for a reader (fmpy's) that opens it itself."""
    open_archive(path, label, limits or ArchiveLimits.from_environment(), description).close()


def read_member(archive: zipfile.ZipFile, name: str, label: str) -> bytes:
    """One member's bytes (from an archive `open_archive` checked: its size is bounded)."""
    try:
        return archive.read(name)
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError) as exc:
        raise ArchiveError(f"cannot read {name} of {label}: {exc}") from None


def extract_archive(path: Path, folder: Path, label: str, limits: ArchiveLimits | None = None) -> None:
    """Every member of the zip at `path` into `folder` (an empty folder of ours), after
    `checked_members`; on any failure `folder` is emptied again and an ArchiveError says why."""
    limits = limits or ArchiveLimits.from_environment()
    folder = Path(folder)
    with open_archive(path, label, limits) as archive:
        try:
            for info in archive.infolist():
                target = folder.joinpath(*_parts(info.filename)) if _parts(info.filename) else folder
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with archive.open(info) as source, open(target, "xb") as sink:
                    shutil.copyfileobj(source, sink, _COPY_CHUNK)
        except BaseException as exc:
            for child in folder.iterdir():
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child)
                else:
                    child.unlink()
            if isinstance(exc, (zipfile.BadZipFile, OSError, EOFError, RuntimeError)):
                raise ArchiveError(f"cannot extract {label} into {folder}: {exc}") from None
            raise
