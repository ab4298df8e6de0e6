"""`sqs-cosim design` and `sqs-cosim run`: the offline design, and one tracking run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..controller.design import Design
from ..errors import ConfigError
from ..experiment import load_experiment
from . import hil

DEFAULT_RESULTS_DIR = Path("results")


def register(sub: argparse._SubParsersAction) -> None:
    design = sub.add_parser("design", help="compute the offline SQS design of an experiment and save it")
    design.add_argument("config", nargs="?", type=Path, help="experiment TOML file (default: the packaged helix)")
    design.add_argument("--out", type=Path, default=Path("design.npz"), help="design file to write (default design.npz)")
    design.set_defaults(handler=_design)

    run = sub.add_parser("run", help="run a tracking co-simulation and write results and plots")
    run.add_argument("--in-process", action="store_true",
                     help="controller in this process, no sockets (same float32 quantization as MAVLink)")
    run.add_argument("--config", type=Path, help="experiment TOML file (default: the packaged helix)")
    run.add_argument("--design", type=Path, help="a design file from 'sqs-cosim design' (default: design now)")
    run.add_argument("--out", type=Path, default=DEFAULT_RESULTS_DIR / "run", help="results folder (default results/run)")
    run.add_argument("--duration", type=float, help="override the experiment's duration_s")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    run.add_argument("--fmu", type=Path, help="plant FMU to run instead of ours (FMI 2.0 or 3.0)")
    run.add_argument("--mapping", type=Path,
                     help="mapping file of the --fmu plant's variables (default: the built-in mapping of our FMU)")
    run.add_argument("--realtime", nargs="?", type=float, const=1.0, default=None, metavar="FACTOR",
                     help="pace simulated time to wall time x FACTOR (default 1)")
    hil.add_mode_flags(run)  # the MAVLink mode's flags: failsafe, lockstep retries, --gcs, --tlog, signing
    run.set_defaults(handler=_run)


def _design(args: argparse.Namespace) -> int:
    from ..tracking_run import make_design

    experiment = load_experiment(args.config)
    design = make_design(experiment)
    design.save(args.out)
    i = design.index_of_max_gamma
    print(f"experiment {experiment.name}: {design.n_points} nominal points every {design.spacing_s:g} s "
          f"over {design.duration_s:g} s")
    print(f"gamma_i: {design.gamma_i.min():.4f} .. {design.gamma_i.max():.4f} (Eq. 8)")
    print(f"gamma = {design.gamma:.4f} = {design.gamma_margin:g} x max gamma_i, the maximum at "
          f"nominal point {i} (t = {design.t_nominal_s[i]:g} s)")
    print(f"saved {args.out}")
    return 0


def _plant_options(args: argparse.Namespace) -> dict:
    """run_in_process's fmu_path, mapping and pacer from --fmu, --mapping and --realtime."""
    from ..cosim.mapping import load_mapping
    from ..cosim.pacing import RealTimePacer

    if args.mapping is not None and args.fmu is None:
        raise ConfigError("--mapping needs --fmu: the mapping describes that FMU's variables")
    options: dict = {}
    if args.fmu is not None:
        options["fmu_path"] = args.fmu
        options["mapping"] = load_mapping(args.mapping) if args.mapping is not None else None
    if args.realtime is not None:
        options["pacer"] = RealTimePacer(args.realtime)
    return options


def _run(args: argparse.Namespace) -> int:
    if not args.in_process:
        from sqs_cosim.bridge.launcher import launch

        return launch(args)  # plant and controller as two processes over MAVLink on loopback
    from ..tracking_run import run_in_process

    experiment = load_experiment(args.config)
    if args.duration is not None:
        if not args.duration > 0:
            raise ConfigError(f"--duration must be positive, got {args.duration}")
        experiment = experiment.with_changes(duration_s=args.duration)
    design = Design.load(args.design) if args.design else None
    summary = run_in_process(experiment, args.out, design=design, plots=not args.no_plots,
                             **_plant_options(args))
    print(f"{summary['mode']} run of {experiment.name}: {summary['steps']} steps, "
          f"{summary['sim_time_s']:g} s simulated in {summary['wall_time_s']:.2f} s "
          f"(real-time factor {summary['real_time_factor']:.1f})")
    print(f"RMS position error {summary['rms_position_error_m']:.3e} m "
          f"(final third {summary['rms_position_error_final_third_m']:.3e} m), "
          f"final {summary['final_position_error_m']:.3e} m; results in {args.out}")
    if "overruns" in summary:
        print(f"real-time x{summary['realtime_factor']:g}: {summary['overruns']} overruns, "
              f"max lateness {summary['max_lateness_ms']:.2f} ms")
    if not summary["complete"]:
        print(f"sqs-cosim: error: run incomplete: {summary['reason']}; the steps up to then are in "
              f"{args.out / 'result.csv'}", file=sys.stderr)
        return 1
    return 0
