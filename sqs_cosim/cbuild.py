"""Compiling sqs-cosim's own C parts (the plant FMU, the controller's step) with gcc.

Shared by `plant.build` and `controller.c_library`: finding gcc, one gcc run with its first
error line in the exception, and a lock so that concurrent builds into one directory take
turns. Each caller decides where its outputs go and when they are stale.
"""

from __future__ import annotations

import contextlib
import shutil
import subprocess
from pathlib import Path

# The flags every part is built with (callers add -shared, include paths and visibility).
COMMON_CFLAGS = (
    "-std=c99", "-O3", "-fPIC", "-Wall", "-Wextra", "-Werror",
    # No fused multiply-add contraction: the same arithmetic on every machine and build.
    "-ffp-contract=off",
    # errno is never read: lets gcc pair sin/cos into sincos and inline sqrt (hot path).
    "-fno-math-errno",
)


def find_gcc(what: str, error: type[Exception]) -> str:
    gcc = shutil.which("gcc")
    if gcc is None:
        raise error(f"gcc not found on PATH; install it (e.g. apt-get install gcc) to build {what}")
    return gcc


def run_gcc(arguments: list[str], what: str, error: type[Exception]) -> None:
    """gcc with `arguments`; `error` with gcc's first error line, then its whole output."""
    result = subprocess.run([find_gcc(what, error), *arguments], capture_output=True, text=True)
    if result.returncode != 0:
        errors = [line for line in result.stderr.splitlines() if "error" in line]
        first = errors[0] if errors else (result.stderr.strip().splitlines() or ["(no output)"])[0]
        raise error(f"gcc failed to compile {what}: {first}\n{result.stderr.strip()}")


@contextlib.contextmanager
def build_lock(build_dir: Path):
    """Serialize builds into one directory (advisory flock; a no-op where fcntl is absent)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - non-POSIX
        yield
        return
    with open(Path(build_dir) / ".build.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
