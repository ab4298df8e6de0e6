"""`sqs-cosim paper`: the paper's Figs. 5 and 6 and their table."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ConfigError
from ..experiment import load_experiment


def register(sub: argparse._SubParsersAction) -> None:
    paper = sub.add_parser("paper", help="reproduce the paper's Figs. 5 and 6 (six runs, six thrusters)")
    paper.add_argument("--out", type=Path, default=Path("results") / "paper", help="results folder (default results/paper)")
    paper.add_argument("--config", type=Path, help="base experiment TOML file (default: the packaged helix)")
    paper.add_argument("--duration", type=float, help="override the experiment's duration_s")
    paper.set_defaults(handler=_paper)


def _paper(args: argparse.Namespace) -> int:
    from ..paper import run_paper

    experiment = load_experiment(args.config)
    if args.duration is not None:
        if not args.duration > 0:
            raise ConfigError(f"--duration must be positive, got {args.duration}")
        experiment = experiment.with_changes(duration_s=args.duration)
    cases = run_paper(experiment, args.out)
    print(f"{'Gamma':>8}  {'initial error':>13}  {'RMS final third (m)':>19}  {'max (m)':>9}  {'final (m)':>9}  saturated")
    for case in cases:
        print(f"{case['Gamma']:8g}  {'yes' if case['initial_error'] else 'no':>13}  "
              f"{case['rms_position_error_final_third_m']:19.3e}  {case['max_position_error_m']:9.3e}  "
              f"{case['final_position_error_m']:9.3e}  {case['saturated_steps']}")
    print(f"figures: {args.out / 'fig5.png'}, {args.out / 'fig6.png'}; table: {args.out / 'paper_summary.json'}")
    incomplete = [c for c in cases if not c["complete"]]
    return 1 if incomplete else 0
