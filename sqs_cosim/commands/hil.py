"""`sqs-cosim plant` and `sqs-cosim controller`: the two sides of the MAVLink bridge, each
alone; and the flags `sqs-cosim run` passes on when it launches both on loopback."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import ConfigError

DEFAULT_PLANT_IDS = (1, 1)          # MAV_COMP_ID_AUTOPILOT1: the vehicle
DEFAULT_CONTROLLER_IDS = (1, 191)   # MAV_COMP_ID_ONBOARD_COMPUTER


def _ids(text: str) -> tuple[int, int]:
    try:
        system, component = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected SYSID,COMPID, got {text!r}") from None
    if not (1 <= system <= 255 and 0 <= component <= 255):
        raise argparse.ArgumentTypeError(f"ids out of range: {text!r}")
    return system, component


def add_realtime_flag(parser: argparse.ArgumentParser) -> None:
    """As `run`'s own: absent = lockstep, `--realtime [FACTOR]` = paced at wall time x FACTOR."""
    parser.add_argument("--realtime", nargs="?", type=float, const=1.0, default=None, metavar="FACTOR",
                        help="pace simulated time to wall time x FACTOR (default 1), failsafe on stale "
                             "setpoints (default: lockstep)")


def add_mode_flags(parser: argparse.ArgumentParser) -> None:
    """Flags shared by `run` (MAVLink mode) and `plant` (`run` has its own --realtime)."""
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
    parser.add_argument("--tlog", metavar="FILE", help="record every packet of the plant's link to FILE (.tlog)")
    parser.add_argument("--signing-key-file", metavar="FILE",
                        help="MAVLink 2 signing with this 32-byte key (raw or hex); unsigned packets refused")


def _add_side_flags(parser: argparse.ArgumentParser, own: tuple[int, int], peer: tuple[int, int]) -> None:
    parser.add_argument("--link", required=True, metavar="URL",
                        help="MAVLink endpoint: udp:HOST:PORT (listen), udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT")
    parser.add_argument("--config", type=Path, help="experiment TOML file (default: the packaged helix)")
    parser.add_argument("--design", type=Path, help="a design file from 'sqs-cosim design' (default: design now)")
    parser.add_argument("--duration", type=float, help="override the experiment's duration_s")
    parser.add_argument("--ids", type=_ids, default=own, metavar="SYS,COMP",
                        help=f"this side's MAVLink system and component id (default {own[0]},{own[1]})")
    parser.add_argument("--peer-ids", type=_ids, default=peer, metavar="SYS,COMP",
                        help=f"the only sender accepted (default {peer[0]},{peer[1]})")
    parser.add_argument("--link-id", type=int, default=None, help="signing link id (default: plant 1, controller 2)")
    parser.add_argument("--port-file", help=argparse.SUPPRESS)  # the launcher learns the bound port here


def register(sub: argparse._SubParsersAction) -> None:
    plant = sub.add_parser("plant", help="run the plant FMU and master, the controller over MAVLink")
    _add_side_flags(plant, DEFAULT_PLANT_IDS, DEFAULT_CONTROLLER_IDS)
    add_realtime_flag(plant)
    add_mode_flags(plant)
    plant.add_argument("--out", type=Path, default=Path("results") / "plant", help="results folder (default results/plant)")
    plant.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    plant.add_argument("--connect-timeout-s", type=float, default=60.0,
                       help="wait this long for the controller's HEARTBEAT (default 60 s)")
    plant.set_defaults(handler=_plant)

    controller = sub.add_parser("controller", help="run the SQS-adaptive controller alone, over MAVLink")
    _add_side_flags(controller, DEFAULT_CONTROLLER_IDS, DEFAULT_PLANT_IDS)
    controller.add_argument("--realtime", action="store_true", help="answer without the lockstep flag")
    controller.add_argument("--signing-key-file", metavar="FILE", help="MAVLink 2 signing key (32 bytes)")
    controller.add_argument("--tlog", metavar="FILE", help="record every packet of this link to FILE")
    controller.add_argument("--idle-s", type=float, default=10.0,
                            help="exit after this long without a state, once states have come (default 10 s)")
    controller.add_argument("--report", help="write this side's link figures to a JSON file at exit")
    controller.set_defaults(handler=_controller)


def load_run_experiment(args: argparse.Namespace):
    from ..experiment import load_experiment

    experiment = load_experiment(args.config)
    if args.duration is not None:
        if not args.duration > 0:
            raise ConfigError(f"--duration must be positive, got {args.duration}")
        experiment = experiment.with_changes(duration_s=args.duration)
    return experiment


def _load_design(args):
    from ..controller.design import Design

    return Design.load(args.design) if args.design else None


def _link_options(args, default_link_id: int):
    from sqs_cosim.bridge.plant_process import LinkOptions

    return LinkOptions(url=args.link, system_id=args.ids[0], component_id=args.ids[1],
                       peer_system_id=args.peer_ids[0], peer_component_id=args.peer_ids[1],
                       signing_key_file=args.signing_key_file,
                       link_id=default_link_id if args.link_id is None else args.link_id, tlog=args.tlog)


def plant_options(args):
    from sqs_cosim.bridge.plant_process import PlantOptions

    for name in ("timeout_ms", "loss_s", "retry_ms", "gcs_rate_hz"):
        value = getattr(args, name)
        if value is not None and not value > 0:
            raise ConfigError(f"--{name.replace('_', '-')} must be positive, got {value}")
    if args.max_retries < 0:
        raise ConfigError(f"--max-retries must be >= 0, got {args.max_retries}")
    if args.realtime is not None and not args.realtime > 0:
        raise ConfigError(f"--realtime factor must be positive, got {args.realtime}")
    return PlantOptions(realtime=args.realtime is not None, realtime_factor=args.realtime or 1.0, retry_ms=args.retry_ms, max_retries=args.max_retries,
                        timeout_ms=args.timeout_ms, loss_s=args.loss_s,
                        connect_timeout_s=getattr(args, "connect_timeout_s", 60.0),
                        gcs=args.gcs, gcs_rate_hz=args.gcs_rate_hz, port_file=getattr(args, "port_file", None))


def _plant(args: argparse.Namespace) -> int:
    from sqs_cosim.bridge.plant_process import run_plant

    experiment = load_run_experiment(args)
    summary = run_plant(experiment, args.out, _link_options(args, 1), plant_options(args),
                        design=_load_design(args), plots=not args.no_plots, progress=True)
    print(f"{summary['mode']} run of {experiment.name}: {summary.get('steps', 0)} steps, "
          f"{summary.get('sim_time_s', 0):g} s simulated; results in {args.out}")
    if not summary["complete"]:
        print(f"sqs-cosim: error: run incomplete: {summary['reason']}", file=sys.stderr)
        return 1
    return 0


def _controller(args: argparse.Namespace) -> int:
    from sqs_cosim.bridge.controller_process import run_controller

    experiment = load_run_experiment(args)
    report = run_controller(experiment, _link_options(args, 2), design=_load_design(args),
                            lockstep=not args.realtime, idle_s=args.idle_s, report=args.report,
                            port_file=args.port_file)
    print(f"controller: {report['steps']} steps answered, {report['dropped']} packets refused; "
          f"ended: {report['reason']}")
    return 0
