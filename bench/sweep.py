"""python -m bench sweep: eight 30 s cases through the sweep engine on an embedded Dask
LocalCluster of 1 and of 2 workers, against the same eight experiments run one after the
other by `run_tracking` in process, in a process of their own, on the same FMU file (what `sqs-cosim
run --in-process --fmu FILE` does after its start-up), in the same run.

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

import concurrent.futures
import multiprocessing
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

from sqs_cosim.run_plan import PlantSource, RunOptions
from sqs_cosim.sweep.cluster import ClusterOptions, dask_client
from sqs_cosim.sweep.engine import run_cases
from sqs_cosim.sweep.study import prepare
from sqs_cosim.tracking_run import InProcessMode, run_tracking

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


def _cpu_s() -> dict[str, float]:
    """CPU seconds of this process (the runs) and of its ended children (each run's
    result.csv writer process)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"run": own.ru_utime + own.ru_stime, "writer": children.ru_utime + children.ru_stime}


_CASES: list = []


def in_process_batch(sweep_file: str) -> tuple[float, float, float]:
    """The eight cases one after the other in process, on the FMU the cases carry
    (no rebuild check); (wall s, run CPU s per case, writer CPU s per case)."""
    if not _CASES:
        _CASES.extend(prepare(Path(sweep_file))[1])
    work = Path(sweep_file).parent
    before = _cpu_s()
    start = time.perf_counter()
    for i, case in enumerate(_CASES):
        # Read anew each time, as `run` reads its experiment file (and the vehicle file).
        run_tracking(case.experiment(), work / f"in-process-{i}", InProcessMode(), PlantSource.fmu(case.fmu_path),
                     RunOptions(plots=False, progress=False))
    elapsed = time.perf_counter() - start
    after = _cpu_s()
    return elapsed, (after["run"] - before["run"]) / CASES, (after["writer"] - before["writer"]) / CASES


def run(rounds: int, steps: int) -> int:
    del steps  # a case is a whole experiment here, not a number of steps
    work = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    (work / "bench.toml").write_text(SWEEP)
    _, cases = prepare(work / "bench.toml")
    cpu: dict[str, list[float]] = {"run": [], "writer": []}  # CPU seconds per case
    # The in-process runs go in a process of their own, as `run` would: here they would share
    # the GIL with the two clusters' schedulers, which live in this process.
    baseline = concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))

    def in_process() -> float:
        elapsed, run_cpu, writer_cpu = baseline.submit(in_process_batch, str(work / "bench.toml")).result()
        cpu["run"].append(run_cpu)
        cpu["writer"].append(writer_cpu)
        return elapsed

    cluster_cpu: dict = {}  # client -> CPU seconds per case, per round
    load_before = os.getloadavg()[0]
    samples: dict[str, list[float]] = {"in process, one after the other": [], "sweep, 1 worker": [],
                                       "sweep, 2 workers": []}
    started = time.perf_counter()
    with dask_client(ClusterOptions(workers=1)) as one, dask_client(ClusterOptions(workers=2)) as two:
        start_s = time.perf_counter() - started
        clients = {"sweep, 1 worker": one, "sweep, 2 workers": two}

        def on_cluster(client) -> float:
            workers_before, own_before = client.run(_cpu_s), _cpu_s()["run"]
            start = time.perf_counter()
            results = run_cases(client, cases, progress=False)
            elapsed = time.perf_counter() - start
            workers_after, own_after = client.run(_cpu_s), _cpu_s()["run"]
            assert all(r.complete for r in results.values()), "a benchmark case failed"
            # CPU of the whole path per case: worker processes (and their writers), and this
            # process (client and schedulers). Unlike wall time, the load from elsewhere
            # hardly moves it.
            used = own_after - own_before + sum(
                workers_after[w][part] - workers_before[w][part] for w in workers_after for part in ("run", "writer"))
            cluster_cpu.setdefault(client, []).append(used / CASES)
            return elapsed

        warm = {name: on_cluster(client) for name, client in clients.items()}
        cluster_cpu.clear()  # the warm-up batches do not count
        in_process()
        for _ in range(rounds):
            samples["in process, one after the other"].append(in_process())
            for name, client in clients.items():
                samples[name].append(on_cluster(client))
    baseline.shutdown()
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
    run_cpu, writer_cpu = statistics.median(cpu["run"]), statistics.median(cpu["writer"])
    # One case alone keeps `busy` cores busy (the run, and its writer on another core). Two
    # workers have the machine's cores for twice that, so their speed-up is at most
    # cores / busy, whatever the engine does.
    busy = (run_cpu + writer_cpu) / (base / CASES)
    bound = min(1.0, (os.cpu_count() or 1) / (2 * busy))
    print(f"  CPU per case: {run_cpu * 1e3:.0f} ms in the run, {writer_cpu * 1e3:.0f} ms in its result.csv writer "
          f"process: a case keeps {busy:.2f} cores busy, so 2 workers on {os.cpu_count()} cores reach an "
          f"efficiency of at most {bound:.2f}")
    in_process_cpu = run_cpu + writer_cpu
    print("  CPU per case of the whole path: in process " f"{in_process_cpu * 1e3:.0f} ms; "
          + "; ".join(f"{name} {statistics.median(cluster_cpu[client]) * 1e3:.0f} ms "
                      f"({statistics.median(cluster_cpu[client]) / in_process_cpu - 1:+.1%})"
                      for name, client in clients.items()))
    ok_efficiency = efficiency >= EFFICIENCY_TARGET
    ok_overhead = overhead <= OVERHEAD_TARGET
    print(f"  parallel efficiency, 2 workers: {efficiency:.2f} (target >= {EFFICIENCY_TARGET}: "
          f"{'met' if ok_efficiency else 'NOT met'})")
    print(f"  per-case overhead against in process: {overhead * 100:+.1f} % "
          f"({(t['sweep, 1 worker'] - base) / CASES * 1e3:+.1f} ms/case; target <= {OVERHEAD_TARGET * 100:g} %: "
          f"{'met' if ok_overhead else 'NOT met'})")
    return 0 if ok_efficiency and ok_overhead else 1
