"""Alternating-round timing shared by the benchmarks."""

from __future__ import annotations

import statistics
import time
from typing import Callable


def alternate(cases: dict[str, Callable[[int], None]], rounds: int, steps: int) -> dict[str, float]:
    """Median microseconds per step of each case, the cases run in turn in every round so
    that a burst of load on a shared machine hits all of them alike."""
    samples: dict[str, list[float]] = {name: [] for name in cases}
    for case in cases.values():  # warm-up: caches, lazy imports, page faults
        case(max(1, steps // 10))
    for _ in range(rounds):
        for name, case in cases.items():
            start = time.perf_counter_ns()
            case(steps)
            samples[name].append((time.perf_counter_ns() - start) / 1e3 / steps)
    return {name: statistics.median(values) for name, values in samples.items()}


def report(title: str, figures: dict[str, float], baseline: str, target: float | None = None) -> bool:
    """Print the figures and their ratio to the baseline; True when the target ratio holds."""
    print(title)
    base = figures[baseline]
    ok = True
    for name, us in figures.items():
        ratio = us / base
        print(f"  {name:<44} {us:9.2f} us/step   {ratio:5.2f}x {baseline}")
        if target is not None and name != baseline:
            ok = ok and ratio <= target
    if target is not None:
        print(f"  target: at most {target}x {baseline}: {'met' if ok else 'NOT met'}")
    return ok
