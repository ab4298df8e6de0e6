"""Alternating-round timing shared by the benchmarks."""

from __future__ import annotations

import contextlib
import os
import statistics
import time
from typing import Callable, Iterable, Iterator


@contextlib.contextmanager
def started_cases(builders: Iterable[tuple[str, Callable[[], object]]]) -> Iterator[dict[str, object]]:
    """The cases (objects with a `close`), started one by one; each is closed when the block
    ends, or when a later one fails to start (so no child process outlives the benchmark)."""
    cases: dict[str, object] = {}
    try:
        for name, build in builders:
            cases[name] = build()
        yield cases
    finally:
        for case in cases.values():
            case.close()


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
        print(f"  {name:<48} {us:9.2f} us/step   {ratio:5.2f}x {baseline}")
        if target is not None and name != baseline:
            ok = ok and ratio <= target
    if target is not None:
        print(f"  target: at most {target}x {baseline}: {'met' if ok else 'NOT met'}")
    return ok


@contextlib.contextmanager
def on_cpu(cpu: int | None):
    """This process on `cpu` alone for the block (None: left where it is), then back."""
    allowed = os.sched_getaffinity(0)
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    try:
        yield
    finally:
        os.sched_setaffinity(0, allowed)


def cpu_argument(text: str) -> int | None:
    """A benchmark child's CPU argument: a number, or 'None' for anywhere."""
    return None if text == "None" else int(text)
