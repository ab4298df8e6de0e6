"""The files a case needs (vehicle, plant FMU, mapping) travel inside its task as bytes, so
that workers need no shared filesystem. A worker writes each file once per machine into a
content-addressed folder of a private cache under its temp dir (mode 0700, this user's), so
later cases with the same file reuse it once its hash is checked again."""

from __future__ import annotations

import dataclasses
import hashlib
import os
import stat
import tempfile
from pathlib import Path

from ..errors import ConfigError


@dataclasses.dataclass(frozen=True)
class FilePayload:
    name: str     # the file's own name (an FMU keeps its .fmu name)
    digest: str   # sha256 of data
    data: bytes = dataclasses.field(repr=False)


class FileReader:
    """The client's side: each file read and hashed once per sweep."""

    def __init__(self) -> None:
        self._read: dict[Path, FilePayload] = {}

    def payload(self, path: Path, what: str, pack=None) -> FilePayload:
        """The file at `path`; `pack(path) -> (name, bytes)` makes what travels instead of the
        file's own bytes (an SSP system packed into one .ssp: `fmu.ssd.packed_system`)."""
        path = Path(path).resolve()
        if path not in self._read:
            try:
                name, data = pack(path) if pack is not None else (path.name, path.read_bytes())
            except OSError as exc:
                raise ConfigError(f"cannot read {what} {path}: {exc.strerror}") from None
            self._read[path] = FilePayload(name, hashlib.sha256(data).hexdigest(), data)
        return self._read[path]


def worker_files_dir() -> Path:
    """This user's private cache of sweep files: $TMPDIR/sqs-cosim-sweep-<uid>/files, the
    first folder made with mode 0700 (`private_folder`)."""
    return private_folder(Path(tempfile.gettempdir()) / f"sqs-cosim-sweep-{os.getuid()}") / "files"


def private_folder(folder: Path) -> Path:
    """`folder`, made with mode 0700 if absent; a ConfigError unless it is a real folder (no
    link) that this user owns and no one else may write in: in a shared temp dir anyone may
    have made it first, and whoever can write in it could plant files there. One of ours that
    others could only read (an older sqs-cosim made it 0755) is closed to 0700."""
    try:
        folder.mkdir(mode=0o700, parents=False)
    except FileExistsError:
        pass
    except OSError as exc:
        raise ConfigError(f"cannot make the sweep's file cache {folder}: {exc.strerror}") from None
    info = folder.lstat()
    mode = stat.S_IMODE(info.st_mode)
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or mode & 0o022:
        what = ("not a folder" if not stat.S_ISDIR(info.st_mode) else f"owned by uid {info.st_uid}"
                if info.st_uid != os.getuid() else f"mode {mode:04o}")
        raise ConfigError(f"the sweep's file cache {folder} is not this user's private folder ({what}): "
                          "remove it, or point TMPDIR elsewhere")
    if mode & 0o077:
        os.chmod(folder, 0o700)
    return folder


def _digest(path: Path) -> str | None:
    """The sha256 of the file at `path` (no link followed), None if there is none."""
    try:
        with open(path, "rb", opener=lambda name, flags: os.open(name, flags | os.O_NOFOLLOW)) as handle:
            return hashlib.file_digest(handle, "sha256").hexdigest()
    except OSError:
        return None


def materialize(payload: FilePayload) -> Path:
    """The payload as a file on this machine: <worker_files_dir>/<sha256>/<name>, reused only when its whole
    content hashes to the payload's digest, else written anew (through a temporary name and
    os.replace, so a concurrent worker never reads half a file)."""
    if hashlib.sha256(payload.data).hexdigest() != payload.digest:
        raise ConfigError(f"the sweep's copy of {payload.name} does not match its digest (damaged in transit)")
    name = Path(payload.name).name
    if name != payload.name or name in ("", ".", ".."):
        raise ConfigError(f"a sweep file's name must be a plain file name, got {payload.name!r}")
    files = worker_files_dir()
    files.mkdir(mode=0o700, exist_ok=True)
    folder = files / payload.digest
    path = folder / name
    if _digest(path) == payload.digest:
        return path
    folder.mkdir(mode=0o700, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".part-")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(payload.data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
