"""python -m bench sweep: eight 30 s cases through the sweep engine on an embedded Dask
LocalCluster of 1 and of 2 workers, against the same eight experiments run one after the
other by `run_in_process` in this process, on the same FMU file (what `sqs-cosim run
--in-process --fmu FILE` does after its start-up), in the same run.

Two figures:
- parallel efficiency = T(1 worker) / (2 x T(2 workers)); target >= 0.8;
- per-case overhead = T(1 worker) / T(in process) - 1: what a case pays for going through
  Dask (its task with the FMU and vehicle bytes, the worker writing them, the result coming
  back); target <= 10 %.
Each T is the wall time of the eight cases, the median over alternating rounds. Cluster
start-up and each worker's first case (imports, the C law and FMU loaded) are outside it:
a warm-up batch runs first on each cluster, and its cost is printed apart.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

from sqs_cosim.sweep.cluster import ClusterOptions, dask_client
from sqs_cosim.sweep.engine import run_cases
from sqs_cosim.sweep.study import prepare
from sqs_cosim.tracking_run import run_in_process

CASES = 8
DURATION_S = 30.0
EFFICIENCY_TARGET = 0.8
OVERHEAD_TARGET = 0.10

SWEEP = f"""
[sweep]
experiment = "helix"

[[sweep.grid]]
key = "experiment.duration_s"
values = [{DURATION_S}]

[[sweep.grid]]
key = "controller.adaptation_gain"
values = [{", ".join(str(1000.0 * k) for k in range(CASES))}]
"""


def run(rounds: int, steps: int) -> int:
    del steps  # a case is a whole experiment here, not a number of steps
    work = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    (work / "bench.toml").write_text(SWEEP)
    _, cases = prepare(work / "bench.toml")
    fmu = cases[0].fmu_path  # the FMU the cases carry: no rebuild check on either side

    def in_process() -> float:
        start = time.perf_counter()
        for i, case in enumerate(cases):
            # Read anew each time, as `run` reads its experiment file (and the vehicle file).
            run_in_process(case.experiment(), work / f"in-process-{i}", plots=False, progress=False, fmu_path=fmu)
        return time.perf_counter() - start

    load_before = os.getloadavg()[0]
    samples: dict[str, list[float]] = {"in process, one after the other": [], "sweep, 1 worker": [],
                                       "sweep, 2 workers": []}
    started = time.perf_counter()
    with dask_client(ClusterOptions(workers=1)) as one, dask_client(ClusterOptions(workers=2)) as two:
        start_s = time.perf_counter() - started
        clients = {"sweep, 1 worker": one, "sweep, 2 workers": two}

        def on_cluster(client) -> float:
            start = time.perf_counter()
            results = run_cases(client, cases, progress=False)
            elapsed = time.perf_counter() - start
            assert all(r.complete for r in results.values()), "a benchmark case failed"
            return elapsed

        warm = {name: on_cluster(client) for name, client in clients.items()}
        in_process()
        for _ in range(rounds):
            samples["in process, one after the other"].append(in_process())
            for name, client in clients.items():
                samples[name].append(on_cluster(client))
    t = {name: statistics.median(values) for name, values in samples.items()}
    base = t["in process, one after the other"]
    efficiency = t["sweep, 1 worker"] / (2 * t["sweep, 2 workers"])
    overhead = t["sweep, 1 worker"] / base - 1
    print(f"sweep engine: {CASES} cases of {DURATION_S:g} s, median of {rounds} alternating rounds "
          f"(1-min load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after, on {os.cpu_count()} cores)")
    for name, seconds in t.items():
        print(f"  {name:<34} {seconds:7.3f} s   {seconds / CASES * 1e3:7.1f} ms/case   {seconds / base:5.2f}x in process")
    print(f"  clusters started in {start_s:.2f} s; first batch (workers warming up): "
          + ", ".join(f"{name} {seconds:.2f} s" for name, seconds in warm.items()))
    ok_efficiency = efficiency >= EFFICIENCY_TARGET
    ok_overhead = overhead <= OVERHEAD_TARGET
    print(f"  parallel efficiency, 2 workers: {efficiency:.2f} (target >= {EFFICIENCY_TARGET}: "
          f"{'met' if ok_efficiency else 'NOT met'})")
    print(f"  per-case overhead against in process: {overhead * 100:+.1f} % "
          f"({(t['sweep, 1 worker'] - base) / CASES * 1e3:+.1f} ms/case; target <= {OVERHEAD_TARGET * 100:g} %: "
          f"{'met' if ok_overhead else 'NOT met'})")
    return 0 if ok_efficiency and ok_overhead else 1
