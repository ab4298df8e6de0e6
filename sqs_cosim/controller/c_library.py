"""The controller's C step (c_law/sqs_law.c): built with gcc on first use, then loaded.

The library's file name carries a hash of its sources and flags, so a changed source gets
a new file (and the older builds are removed) and an existing file is never stale; builds go to a temporary name and are
moved into place, under the build directory's lock, so a concurrent or interrupted build
never leaves a half-written library. From a checkout it goes to build/c_law/, otherwise to
the user's cache directory.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import tempfile
from importlib import resources
from pathlib import Path

from ..cbuild import COMMON_CFLAGS, build_lock, run_gcc
from ..errors import NativeBuildError

SOURCES = ("sqs_law.c", "sqs_law.h")
CFLAGS = (*COMMON_CFLAGS, "-shared", "-fvisibility=hidden")


def source_dir() -> Path:
    return Path(str(resources.files("sqs_cosim.controller") / "c_law"))


def default_build_dir() -> Path:
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").is_file() and (root / "sqs_cosim").is_dir():
        return root / "build" / "c_law"
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "sqs-cosim" / "c_law"


def _digest(src: Path) -> str:
    digest = hashlib.sha256()
    for name in SOURCES:
        path = src / name
        if not path.is_file():
            raise NativeBuildError(f"controller C source {path} is missing; reinstall sqs-cosim")
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    digest.update(" ".join(CFLAGS).encode())
    return digest.hexdigest()[:16]


def build_law_library(build_dir: str | Path | None = None, src: str | Path | None = None) -> Path:
    """Path of the compiled law for these sources, compiling it if it is not there yet."""
    src = Path(src) if src is not None else source_dir()
    out = Path(build_dir) if build_dir is not None else default_build_dir()
    library = out / f"sqs_law-{_digest(src)}.so"
    if library.is_file():
        return library
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise NativeBuildError(f"cannot create the build directory {out}: {exc.strerror}") from None
    with build_lock(out):
        if library.is_file():  # built by another process while this one waited
            return library
        with tempfile.TemporaryDirectory(prefix=".building-", dir=out) as tmp:
            partial = Path(tmp) / library.name
            run_gcc([*CFLAGS, f"-I{src}", str(src / "sqs_law.c"), "-o", str(partial), "-lm"],
                    "the controller's C step", NativeBuildError)
            os.replace(partial, library)
        for old in out.glob("sqs_law-*.so"):  # builds of older sources (a process that has one
            if old != library:                 # loaded keeps it: unlinking does not unmap it)
                old.unlink(missing_ok=True)
    return library


@functools.cache
def load_law_library() -> ctypes.CDLL:
    """The default build of the law, loaded once per process (a library is immutable)."""
    return ctypes.CDLL(str(build_law_library()))
