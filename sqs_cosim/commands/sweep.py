"""`sqs-cosim sweep`: many experiments on Dask, from a sweep file (docs/sweeps.md); and the
cluster flags that `paper` shares."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

MAX_FAILURES_SHOWN = 5


def add_cluster_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--workers", type=int, metavar="N",
                        help="worker processes of the embedded Dask LocalCluster, one thread each (default: the cores)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on an existing Dask cluster instead, e.g. tcp://HOST:8786")


def cluster_options_from(args: argparse.Namespace):
    from ..sweep.cluster import ClusterOptions

    return ClusterOptions(workers=args.workers, scheduler=args.scheduler)


def register(sub: argparse._SubParsersAction) -> None:
    sweep = sub.add_parser("sweep", help="run a sweep or Monte-Carlo study of experiments on Dask")
    sweep.add_argument("file", type=Path, metavar="FILE", help="sweep TOML file (see docs/sweeps.md)")
    sweep.add_argument("--out", type=Path, help="results folder (default results/sweep-<FILE's name>)")
    add_cluster_flags(sweep)
    sweep.add_argument("--keep-results", action="store_true",
                       help="keep every case's run folder (result.csv, summary.json, plots) in OUT/cases/<case>/")
    sweep.add_argument("--resume", action="store_true", help="skip the cases already in OUT/cases.csv")
    sweep.add_argument("--max-cases", type=int, default=None, metavar="N",
                       help="refuse a sweep of more cases than N (default 100000)")
    sweep.set_defaults(handler=_sweep)


def _sweep(args: argparse.Namespace) -> int:
    from ..cosim.stop_signals import stop_on_sigterm
    from ..errors import ConfigError
    from ..output_paths import check_output_folder
    from ..sweep.study import DEFAULT_MAX_CASES, prepare, run_sweep

    cluster = cluster_options_from(args)  # every check before the cluster starts
    out = args.out if args.out is not None else Path("results") / f"sweep-{args.file.stem}"
    check_output_folder(out)
    max_cases = args.max_cases if args.max_cases is not None else DEFAULT_MAX_CASES
    if max_cases < 1:
        raise ConfigError(f"--max-cases must be a whole number >= 1, got {max_cases}")
    sweep, cases = prepare(args.file, max_cases)
    with stop_on_sigterm():  # a SIGTERM unwinds: sweep.json says "interrupted", cases.csv keeps every case done
        report = run_sweep(sweep, cases, out, cluster, keep_results=args.keep_results, resume=args.resume)
    earlier = f" ({report.failed_before} of them failed)" if report.failed_before else ""
    print(f"{report.cases} cases: {report.ran} run, {len(report.failed)} failed, {report.skipped} already done{earlier}; "
          f"{report.wall_s:.1f} s on {cluster.describe()}; results in {out / 'cases.csv'}")
    for case_id, reason in report.failed[:MAX_FAILURES_SHOWN]:
        print(f"sqs-cosim: case {case_id} failed: {reason}", file=sys.stderr)
    if len(report.failed) > MAX_FAILURES_SHOWN:
        print(f"sqs-cosim: {len(report.failed) - MAX_FAILURES_SHOWN} more failed cases: see {out / 'cases.csv'}",
              file=sys.stderr)
    return 0 if report.ok else 1
