"""Real-time pacing: simulated time held to wall time x factor.

Every target is computed from the origin (origin + sim_time / factor), never from the last
wait, so lateness in one period is not carried into the next: no drift accumulates. The wait
sleeps until shortly before the target (the OS wakes a sleeper up to about a millisecond
late) and spins on the clock for the rest, which lands within microseconds of it.
"""

from __future__ import annotations

import time

from ..errors import ConfigError

SPIN_S = 1e-3  # the last stretch before a target is spun, not slept
OVERRUN_TOLERANCE_S = 1e-3  # later than this counts as an overrun


class RealTimePacer:
    """`wait_until(t)` returns when the wall clock reaches origin + t / factor."""

    def __init__(self, factor: float = 1.0, tolerance_s: float = OVERRUN_TOLERANCE_S, clock=time.perf_counter,
                 sleep=time.sleep):
        if not factor > 0:
            raise ConfigError(f"real-time factor must be positive, got {factor}")
        self.factor = float(factor)
        self.tolerance_s = tolerance_s
        self.overruns = 0
        self.max_lateness_s = 0.0
        self._clock = clock
        self._sleep = sleep
        self._origin: float | None = None

    def start(self) -> None:
        """Take the wall-clock origin: simulated time 0 is now."""
        self._origin = self._clock()
        self.overruns = 0
        self.max_lateness_s = 0.0

    def wait_until(self, sim_time_s: float) -> float:
        """Wait until wall = origin + sim_time_s / factor; the lateness in s (0 when on time)."""
        if self._origin is None:
            self.start()
        target = self._origin + sim_time_s / self.factor
        now = self._clock()
        lateness = now - target
        if lateness > 0.0:
            if lateness > self.tolerance_s:
                self.overruns += 1
            self.max_lateness_s = max(self.max_lateness_s, lateness)
            return lateness
        if target - now > SPIN_S:
            self._sleep(target - now - SPIN_S)
        while self._clock() < target:
            pass
        return 0.0

    def summary(self) -> dict[str, float | int]:
        """The summary.json figures of a paced run."""
        return {"realtime_factor": self.factor, "overruns": self.overruns,
                "max_lateness_ms": self.max_lateness_s * 1e3}
