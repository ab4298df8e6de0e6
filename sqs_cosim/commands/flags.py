"""The flags that several subcommands share, each defined once with its check, and the one
report of a finished run (`report_run`)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from ..errors import ConfigError


def add_experiment_flags(parser: argparse.ArgumentParser, design: bool = True) -> None:
    parser.add_argument("--config", type=Path, help="experiment TOML file (default: the packaged helix)")
    if design:
        parser.add_argument("--design", type=Path, help="a design file from 'sqs-cosim design' (default: design now)")
    parser.add_argument("--duration", type=float, help="override the experiment's duration_s")


def add_plant_fmu_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fmu", type=Path, help="plant FMU to run instead of ours (FMI 2.0 or 3.0)")
    parser.add_argument("--ssp", type=Path, metavar="FILE",
                        help="an SSP system of FMUs (.ssp, or .ssd next to its FMUs) as the plant; needs --mapping")
    parser.add_argument("--mapping", type=Path,
                        help="mapping file of the --fmu plant's variables or the --ssp system's connectors "
                             "(default: the built-in mapping of our FMU)")


def add_realtime_flag(parser: argparse.ArgumentParser) -> None:
    """Absent: lockstep (or as fast as possible in-process); `--realtime [FACTOR]`: paced at
    wall time x FACTOR (default 1)."""
    parser.add_argument("--realtime", nargs="?", type=float, const=1.0, default=None, metavar="FACTOR",
                        help="pace simulated time to wall time x FACTOR (default 1); over MAVLink, not in "
                             "lockstep, with a failsafe on stale setpoints")


def add_link_record_flags(parser: argparse.ArgumentParser) -> None:
    """Signing and the tlog, for every side of a link."""
    parser.add_argument("--tlog", type=Path, metavar="FILE", help="record every packet of the link to FILE (.tlog)")
    parser.add_argument("--signing-key-file", type=Path, metavar="FILE",
                        help="MAVLink 2 signing with this 32-byte key (raw or hex); unsigned packets refused")


def add_vehicle_link_flags(parser: argparse.ArgumentParser) -> None:
    """The vehicle side's protocol flags (`plant`, and `run` over MAVLink)."""
    parser.add_argument("--timeout-ms", type=float,
                        help="real time: setpoint age that triggers zero thrust (default 3 controller periods)")
    parser.add_argument("--loss-s", type=float, default=3.0,
                        help="real time: no fresh setpoint for this long ends the run (default 3 s)")
    parser.add_argument("--retry-ms", type=float, default=50.0,
                        help="lockstep: re-send the state after this long without its setpoint (default 50 ms)")
    parser.add_argument("--max-retries", type=int, default=100,
                        help="lockstep: re-sends of one state before the run stops (default 100)")
    parser.add_argument("--gcs", metavar="URL", help="stream telemetry to a ground station, e.g. udpout:127.0.0.1:14550")
    parser.add_argument("--gcs-rate-hz", type=float, default=10.0, help="GCS telemetry rate (default 10 Hz)")
    parser.add_argument("--origin", metavar="LAT,LON[,ALT]",
                        help="where the local NED origin (home) is on Earth, for GLOBAL_POSITION_INT: degrees and "
                             "metres above sea level (default: ArduPilot SITL's home, -35.363261,149.165230,0)")


def add_autopilot_flag(parser: argparse.ArgumentParser) -> None:
    """`--autopilot`: whose MAVLink the side speaks (`plant`, `controller`, `run`)."""
    parser.add_argument("--autopilot", choices=("generic", "ardusub"), default="generic",
                        help="generic: sqs-cosim's own profile (ODOMETRY / HIL_ACTUATOR_CONTROLS); ardusub: ArduSub's "
                             "(the plant emulates ArduSub, the controller drives one: docs/ardusub.md)")


def add_ardusub_vehicle_flags(parser: argparse.ArgumentParser) -> None:
    """The emulated ArduSub's flags (`plant`, `run`)."""
    parser.add_argument("--ardusub-params", type=Path, metavar="FILE",
                        help="ardusub: a TOML file of ArduSub parameters ([params]) and emulation settings "
                             "([emulation]) over ArduSub's defaults")


def add_ardusub_station_flags(parser: argparse.ArgumentParser) -> None:
    """The controller's flags on ArduSub's terms (`controller`, `run`)."""
    parser.add_argument("--ardusub-input", choices=("manual_control", "rc_passthrough"), default=None,
                        help="ardusub: drive through MANUAL_CONTROL and ArduSub's mixer (default), or one PWM per "
                             "thruster by RC_CHANNELS_OVERRIDE 9-16 (SERVO1..8_FUNCTION = 59..66)")
    parser.add_argument("--ardusub-gain", type=float, default=None,
                        help="ardusub: the joystick gain the vehicle reports (PilotGain; ArduSub's default 0.5)")
    parser.add_argument("--ardusub-stale-ms", type=float, default=None,
                        help="ardusub: a state older than this (vehicle time) stops the controller: neutral, "
                             "release, disarm (default 300 ms)")


def check_outputs(args: argparse.Namespace) -> None:
    """--out (a results folder), --tlog and --report (files): writable, before any work."""
    from ..output_paths import check_output_file, check_output_folder

    if getattr(args, "out", None) is not None:
        check_output_folder(args.out)
    for flag in ("tlog", "report"):
        if getattr(args, flag, None) is not None:
            check_output_file(Path(getattr(args, flag)), f"--{flag}")


def experiment_from(args: argparse.Namespace):
    """The experiment of --config, with --duration applied."""
    from ..experiment import load_experiment

    experiment = load_experiment(args.config)
    if args.duration is not None:
        if not args.duration > 0:
            raise ConfigError(f"--duration must be positive, got {args.duration}")
        experiment = experiment.with_changes(duration_s=args.duration)
    return experiment


def design_from(args: argparse.Namespace):
    from ..controller.offline_design import Design

    return Design.load(args.design) if args.design else None


def mapping_from(args: argparse.Namespace):
    """The loaded --mapping (None: the built-in one), checked to go with --fmu or --ssp."""
    from ..mapping.plant_mapping import load_mapping

    ssp = getattr(args, "ssp", None)
    if args.fmu is not None and ssp is not None:
        raise ConfigError("--fmu and --ssp both name the plant; give one")
    if args.mapping is not None and args.fmu is None and ssp is None:
        raise ConfigError("--mapping needs --fmu: the mapping describes that FMU's variables "
                          "(or --ssp: a system's connectors)")
    if ssp is not None and args.mapping is None:
        raise ConfigError("--ssp needs --mapping: a mapping file that names the system's connectors")
    return load_mapping(args.mapping.resolve()) if args.mapping is not None else None


def realtime_factor_from(args: argparse.Namespace) -> float | None:
    if args.realtime is not None and not args.realtime > 0:
        raise ConfigError(f"--realtime factor must be positive, got {args.realtime}")
    return args.realtime


def vehicle_options_from(args: argparse.Namespace, port_file: str | None = None, connect_timeout_s: float = 60.0):
    from ..bridge.messages import parse_origin
    from ..bridge.options import VehicleOptions

    params = getattr(args, "ardusub_params", None)
    return VehicleOptions(realtime_factor=realtime_factor_from(args), retry_ms=args.retry_ms,
                          max_retries=args.max_retries, timeout_ms=args.timeout_ms, loss_s=args.loss_s,
                          connect_timeout_s=connect_timeout_s, gcs=args.gcs, gcs_rate_hz=args.gcs_rate_hz,
                          port_file=port_file, origin=parse_origin(args.origin) if args.origin else None,
                          autopilot=getattr(args, "autopilot", "generic"),
                          ardusub_params=str(params) if params is not None else None)


ARDUSUB_FLAGS = ("ardusub_params", "ardusub_input", "ardusub_gain", "ardusub_stale_ms")


def check_autopilot_flags(args: argparse.Namespace) -> None:
    """The --ardusub-* flags only go with --autopilot ardusub."""
    if getattr(args, "autopilot", "generic") == "ardusub":
        return
    for flag in ARDUSUB_FLAGS:
        if getattr(args, flag, None) is not None:
            raise ConfigError(f"--{flag.replace('_', '-')} needs --autopilot ardusub")


def station_options_from(args: argparse.Namespace, connect_timeout_s: float = 30.0):
    """The controller's options on ArduSub's terms (the vehicle's pace from --realtime)."""
    from ..bridge.options import StationOptions

    factor = realtime_factor_from(args)
    given = {name: value for name, value in (("input", args.ardusub_input), ("gain", args.ardusub_gain),
                                             ("stale_ms", args.ardusub_stale_ms)) if value is not None}
    return StationOptions(connect_timeout_s=connect_timeout_s, realtime_factor=factor if factor is not None else 1.0,
                          **given)


def end_when_stuck(out: Path):
    """`run_tracking`'s when_stuck for a command: a run whose loop is stuck in a plant call
    when Ctrl-C or SIGTERM comes is reported as any incomplete run is, then the process ends
    at once (its main thread would never return from that call to end it)."""
    def end(summary: dict[str, Any]) -> None:
        code = report_run(summary, out)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)

    return end


def report_run(summary: dict[str, Any], out: Path) -> int:
    """What a finished run prints (stdout; warnings and the error line on stderr); the exit status."""
    for warning in summary.get("warnings") or ():
        print(f"sqs-cosim: warning: {warning}", file=sys.stderr)
    if summary.get("sim_time_s") is not None:
        print(f"{summary['mode']} run of {summary.get('experiment', 'the experiment')}: {summary['steps']} steps, "
              f"{summary['sim_time_s']:g} s simulated in {summary['wall_time_s']:.2f} s "
              f"(real-time factor {summary['real_time_factor'] or float('inf'):.1f})")
    if summary.get("rms_position_error_m") is not None:
        print(f"RMS position error {summary['rms_position_error_m']:.3e} m "
              f"(final third {summary['rms_position_error_final_third_m']:.3e} m), "
              f"final {summary['final_position_error_m']:.3e} m; results in {out}")
    if summary.get("overruns") is not None:
        print(f"real-time x{summary['realtime_factor']:g}: {summary['overruns']} overruns, "
              f"max lateness {summary['max_lateness_ms']:.2f} ms")
    link = summary.get("link") or {}
    if link.get("suspicious"):
        print(f"sqs-cosim: warning: a second voice on the link: {link.get('setpoint_sources')} setpoint sources, "
              f"{link.get('conflicting_setpoints')} conflicting and {link.get('future_setpoints')} future setpoints "
              "(see link in summary.json; sign the link to refuse forgeries)", file=sys.stderr)
    if not summary.get("complete"):
        print(f"sqs-cosim: error: run incomplete: {summary.get('reason')}; the steps up to then are in "
              f"{out / 'result.csv'}", file=sys.stderr)
        return 1
    return 0
