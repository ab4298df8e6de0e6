"""SIGTERM as an exception, so a terminated run finishes its observers like a Ctrl-C does."""

from __future__ import annotations

import contextlib
import signal
import threading


class RunStopped(Exception):
    """The run was asked to stop (SIGTERM)."""


@contextlib.contextmanager
def stop_on_sigterm():
    """Within the block, SIGTERM raises RunStopped in the main thread (a no-op elsewhere)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise RunStopped(f"terminated ({signal.Signals(signum).name})")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
