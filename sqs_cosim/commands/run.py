"""`sqs-cosim design` and `sqs-cosim run`: the offline design, and one tracking run in any mode."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ConfigError
from . import flags

DEFAULT_RESULTS_DIR = Path("results")


def register(sub: argparse._SubParsersAction) -> None:
    design = sub.add_parser("design", help="compute the offline SQS design of an experiment and save it")
    design.add_argument("config", nargs="?", type=Path, help="experiment TOML file (default: the packaged helix)")
    design.add_argument("--out", type=Path, default=Path("design.npz"), help="design file to write (default design.npz)")
    design.add_argument("--duration", type=float, help="override the experiment's duration_s (the run's must match)")
    design.set_defaults(handler=_design)

    run = sub.add_parser("run", help="run a tracking co-simulation and write results and plots")
    run.add_argument("--in-process", action="store_true",
                     help="controller in this process, no sockets (same float32 quantization as MAVLink)")
    flags.add_experiment_flags(run)
    run.add_argument("--out", type=Path, default=DEFAULT_RESULTS_DIR / "run", help="results folder (default results/run)")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    flags.add_plant_fmu_flags(run)
    flags.add_realtime_flag(run)
    flags.add_vehicle_link_flags(run)  # MAVLink only: failsafe, lockstep retries, --gcs
    flags.add_link_record_flags(run)
    flags.add_autopilot_flag(run)
    flags.add_ardusub_vehicle_flags(run)
    flags.add_ardusub_station_flags(run)
    run.add_argument("--cpu", metavar="auto|none|N", default=None,
                     help="MAVLink: the CPU the plant and the controller share (default auto: in lockstep the "
                          "quietest CPU, the result writer on the others; none: the scheduler's choice)")
    run.add_argument("--no-signing", action="store_true",
                     help="an unsigned link (default: signed with a fresh random key per run, or --signing-key-file)")
    run.set_defaults(handler=_run)


def _design(args: argparse.Namespace) -> int:
    from ..output_paths import check_output_file
    from ..run_setup import make_design

    check_output_file(args.out, "--out")
    experiment = flags.experiment_from(args)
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


def _run(args: argparse.Namespace) -> int:
    flags.check_outputs(args)  # every check before any file or process
    flags.check_autopilot_flags(args)
    experiment = flags.experiment_from(args)
    mapping = flags.mapping_from(args)
    if args.in_process:
        for flag in ("gcs", "tlog", "signing_key_file", "timeout_ms", "ardusub_params", "cpu"):
            if getattr(args, flag) is not None:
                raise ConfigError(f"--{flag.replace('_', '-')} is a MAVLink flag; drop it or drop --in-process")
        if args.autopilot != "generic":
            raise ConfigError("--autopilot ardusub is a MAVLink profile; drop it or drop --in-process")
        from ..tracking_run import run_in_process

        summary = run_in_process(experiment, args.out, design=flags.design_from(args), plots=not args.no_plots,
                                 fmu_path=args.fmu, mapping=mapping, realtime_factor=flags.realtime_factor_from(args),
                                 ssp_path=args.ssp, when_stuck=flags.end_when_stuck(args.out))
    else:
        from ..bridge.launcher import LaunchOptions, launch
        from ..cpu_affinity import AUTO, parse_cpu_choice

        if args.no_signing and args.signing_key_file is not None:
            raise ConfigError("--no-signing and --signing-key-file contradict each other; give one")
        cpu = parse_cpu_choice(args.cpu) if args.cpu is not None else AUTO
        options = LaunchOptions(out_dir=args.out, cpu=cpu, vehicle=flags.vehicle_options_from(args),
                                experiment_file=args.config, duration_s=args.duration, design_file=args.design,
                                fmu=args.fmu, mapping=args.mapping, ssp=args.ssp, tlog=args.tlog,
                                signing_key_file=args.signing_key_file, signing=not args.no_signing,
                                plots=not args.no_plots,
                                station=flags.station_options_from(args) if args.autopilot == "ardusub" else None)
        summary = launch(experiment, options, mapping)  # two processes over MAVLink on loopback
    return flags.report_run(summary, args.out)
