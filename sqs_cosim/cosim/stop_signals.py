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


class StopRequest:
    """Set by the first SIGINT or SIGTERM within `stop_at_period_end`; `reason` says which."""

    def __init__(self) -> None:
        self.reason: str | None = None


_REASONS = {signal.SIGINT: "interrupted (SIGINT)", signal.SIGTERM: "terminated (SIGTERM)"}


@contextlib.contextmanager
def stop_at_period_end():
    """Within the block, the first SIGINT or SIGTERM only sets the yielded request's reason,
    which the master checks between controller periods: so a stopped run has recorded exactly
    the periods it counts (a stop raised mid-period could land after a row was sent and
    before it was counted). A second signal stops at once (a hung FMU can still be left).
    A no-op outside the main thread."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def handler(signum, frame):
        if request.reason is not None:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            raise RunStopped(_REASONS[signum])
        request.reason = _REASONS[signum]

    previous = {s: signal.signal(s, handler) for s in _REASONS}
    try:
        yield request
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
