"""The files a case needs (vehicle, plant FMU, mapping) travel inside its task as bytes, so
that workers need no shared filesystem. A worker writes each file once per machine into a
content-addressed folder under its temp dir, so later cases with the same file reuse it."""

from __future__ import annotations

import dataclasses
import hashlib
import os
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

    def payload(self, path: Path, what: str) -> FilePayload:
        path = Path(path).resolve()
        if path not in self._read:
            try:
                data = path.read_bytes()
            except OSError as exc:
                raise ConfigError(f"cannot read {what} {path}: {exc.strerror}") from None
            self._read[path] = FilePayload(path.name, hashlib.sha256(data).hexdigest(), data)
        return self._read[path]


def worker_files_dir() -> Path:
    return Path(tempfile.gettempdir()) / f"sqs-cosim-sweep-{os.getuid()}" / "files"


def materialize(payload: FilePayload, root: Path | None = None) -> Path:
    """The payload as a file on this machine: root/<digest>/<name>, written once (through a
    temporary name and os.replace, so a concurrent worker never reads half a file)."""
    folder = (root if root is not None else worker_files_dir()) / payload.digest[:32]
    path = folder / payload.name
    if path.is_file() and path.stat().st_size == len(payload.data):
        return path
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".part-")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(payload.data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
