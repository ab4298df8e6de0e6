"""Where a MAVLink lockstep run's processes run: the plant and the controller share one CPU,
the result writer gets the others.

In lockstep the plant and the controller never compute at the same time: each waits for the
other's datagram. On two CPUs every hand-off is a wakeup across CPUs, which on a virtual
machine costs the waking side an inter-processor interrupt through the hypervisor; on one
CPU it is a plain context switch. On the 2-core machine of docs/benchmarks.md ("The whole
HIL run") a raw UDP round trip between two Python processes took 191 us across CPUs and
25 us on one, and the lockstep step 350 us unpinned against 220 us placed this way. The
result writer formats rows while the loop runs, so it goes where the loop is not.

Linux only (`os.sched_setaffinity`); elsewhere nothing is pinned.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from .errors import ConfigError

AUTO = "auto"
NONE = "none"
_PROC_STAT = Path("/proc/stat")


def parse_cpu_choice(text: str) -> str | int | None:
    """A --cpu value: 'auto' (AUTO), 'none' (None) or a CPU number (int)."""
    if text == AUTO:
        return AUTO
    if text == NONE:
        return None
    if text.isdigit():
        return int(text)
    raise ConfigError(f"bad --cpu {text!r}: expected auto, none or a CPU number (e.g. --cpu 1)")


def allowed_cpus() -> frozenset[int] | None:
    """The CPUs this process may run on; None where the platform cannot pin."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    return frozenset(os.sched_getaffinity(0))


def idle_ticks(stat_text: str) -> dict[int, int]:
    """Per-CPU idle + iowait ticks out of /proc/stat's text (its 'cpuN ...' lines)."""
    ticks = {}
    for line in stat_text.splitlines():
        name, _, rest = line.partition(" ")
        if name.startswith("cpu") and name[3:].isdigit():
            fields = rest.split()
            ticks[int(name[3:])] = int(fields[3]) + int(fields[4])
    return ticks


def quietest_cpu(allowed: frozenset[int], before: dict[int, int], after: dict[int, int]) -> int:
    """The allowed CPU idle the longest between two samples; on a tie the highest-numbered
    (CPU 0 usually takes the most interrupts). So a second run at once gets another CPU."""
    return max(allowed, key=lambda cpu: (after.get(cpu, 0) - before.get(cpu, 0), cpu))


def choose_loop_cpu(allowed: frozenset[int], sample_s: float = 0.05) -> int:
    """The CPU for the plant and the controller: the quietest over `sample_s` (the highest
    allowed one where /proc/stat cannot be read)."""
    try:
        before = idle_ticks(_PROC_STAT.read_text())
        time.sleep(sample_s)
        after = idle_ticks(_PROC_STAT.read_text())
    except OSError:
        return max(allowed)
    return quietest_cpu(allowed, before, after)


def check_cpu(cpu: int, allowed: frozenset[int] | None) -> None:
    """A ConfigError unless this process may run on `cpu`."""
    if allowed is None:
        raise ConfigError(f"--cpu {cpu}: this platform cannot pin processes to a CPU; drop --cpu")
    if cpu not in allowed:
        raise ConfigError(f"--cpu {cpu}: this process may run only on CPUs {format_cpus(allowed)}; "
                          f"pick one of them, or --cpu none")


def pin_this_process(cpu: int) -> frozenset[int] | None:
    """Pin this process to `cpu`; the CPUs it was allowed besides (for its helpers), None if none."""
    allowed = allowed_cpus()
    check_cpu(cpu, allowed)
    try:
        os.sched_setaffinity(0, {cpu})
    except OSError as exc:  # e.g. the cpuset changed since the check
        raise ConfigError(f"--cpu {cpu}: cannot pin this process there ({exc.strerror}); "
                          f"pick another CPU, or --cpu none") from None
    return (allowed - {cpu}) or None


def move_process(pid: int, cpus: frozenset[int]) -> None:
    """Let process `pid` run on `cpus` only (a process that has already gone is left alone)."""
    try:
        os.sched_setaffinity(pid, cpus)
    except (ProcessLookupError, PermissionError):
        pass


def format_cpus(cpus) -> str:
    return ",".join(str(cpu) for cpu in sorted(cpus))
