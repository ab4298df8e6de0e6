"""`sqs-cosim paper`: the paper's Figs. 5 and 6 and their table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import flags
from .sweep import add_cluster_flags, cluster_options_from


def register(sub: argparse._SubParsersAction) -> None:
    paper = sub.add_parser("paper", help="reproduce the paper's Figs. 5 and 6 (six runs, six thrusters)")
    paper.add_argument("--out", type=Path, default=Path("results") / "paper", help="results folder (default results/paper)")
    flags.add_experiment_flags(paper, design=False)  # each case makes its own design
    add_cluster_flags(paper)  # the six cases run on Dask, as a sweep's do
    paper.set_defaults(handler=_paper)


def _paper(args: argparse.Namespace) -> int:
    from ..output_paths import check_output_folder
    from ..paper import run_paper

    experiment = flags.experiment_from(args)
    check_output_folder(args.out)
    cases = run_paper(experiment, args.out, cluster=cluster_options_from(args))
    print(f"{'Gamma':>8}  {'initial error':>13}  {'RMS final third (m)':>19}  {'max (m)':>9}  {'final (m)':>9}  saturated")
    for case in cases:
        print(f"{case['Gamma']:8g}  {'yes' if case['initial_error'] else 'no':>13}  "
              f"{case['rms_position_error_final_third_m']:19.3e}  {case['max_position_error_m']:9.3e}  "
              f"{case['final_position_error_m']:9.3e}  {case['saturated_steps']}")
    print(f"figures: {args.out / 'fig5.png'}, {args.out / 'fig6.png'}; table: {args.out / 'paper_summary.json'}")
    incomplete = [c for c in cases if not c["complete"]]
    for case in incomplete:
        print(f"sqs-cosim: case Gamma = {case['Gamma']:g} ({'nonzero' if case['initial_error'] else 'zero'} initial "
              f"error) incomplete: {case.get('reason')}", file=sys.stderr)
    return 1 if incomplete else 0
