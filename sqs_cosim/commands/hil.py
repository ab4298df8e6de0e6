"""`sqs-cosim plant` and `sqs-cosim controller`: the two sides of the MAVLink bridge, each
alone (`sqs-cosim run` launches both on loopback)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..cpu_affinity import pin_this_process
from ..errors import ConfigError
from . import flags

DEFAULT_PLANT_IDS = (1, 1)          # MAV_COMP_ID_AUTOPILOT1: the vehicle
DEFAULT_CONTROLLER_IDS = (1, 191)   # MAV_COMP_ID_ONBOARD_COMPUTER
ARDUSUB_STATION_IDS = (255, 190)    # ArduSub's SYSID_MYGCS default; MAV_COMP_ID_MISSIONPLANNER
ARDUSUB_VEHICLE_IDS = (1, 1)        # SYSID_THISMAV, the autopilot component


def _ids(text: str) -> tuple[int, int]:
    try:
        system, component = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected SYSID,COMPID, got {text!r}") from None
    if not (1 <= system <= 255 and 0 <= component <= 255):
        raise argparse.ArgumentTypeError(f"ids out of range: {text!r}")
    return system, component


def _add_side_flags(parser: argparse.ArgumentParser, own: tuple[int, int], peer: tuple[int, int]) -> None:
    parser.add_argument("--link", required=True, metavar="URL",
                        help="MAVLink endpoint: udp:HOST:PORT (listen), udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT")
    flags.add_experiment_flags(parser)
    flags.add_realtime_flag(parser)
    flags.add_link_record_flags(parser)
    parser.add_argument("--ids", type=_ids, default=None, metavar="SYS,COMP",
                        help=f"this side's MAVLink system and component id (default {own[0]},{own[1]}"
                             + ("; with --autopilot ardusub the GCS's, 255,190)" if own == DEFAULT_CONTROLLER_IDS else
                                "; the emulated ArduSub is SYSID_THISMAV, component 1)"))
    parser.add_argument("--peer-ids", type=_ids, default=None, metavar="SYS,COMP",
                        help=f"the only sender accepted (default {peer[0]},{peer[1]}"
                             + ("; with --autopilot ardusub the vehicle, 1,1)" if own == DEFAULT_CONTROLLER_IDS else
                                "; the emulated ArduSub hears everyone)"))
    flags.add_autopilot_flag(parser)
    parser.add_argument("--link-id", type=int, default=None, help="signing link id (default: plant 1, controller 2)")
    parser.add_argument("--cpu", type=int, default=None, metavar="N",
                        help="run this side on CPU N only (sqs-cosim run puts both sides of a lockstep run on "
                             "one CPU; docs/benchmarks.md#the-whole-hil-run)")
    parser.add_argument("--port-file", help=argparse.SUPPRESS)  # the launcher learns the bound port here


def register(sub: argparse._SubParsersAction) -> None:
    plant = sub.add_parser("plant", help="run the plant FMU and master, the controller over MAVLink")
    _add_side_flags(plant, DEFAULT_PLANT_IDS, DEFAULT_CONTROLLER_IDS)
    flags.add_plant_fmu_flags(plant)
    flags.add_vehicle_link_flags(plant)
    flags.add_ardusub_vehicle_flags(plant)
    plant.add_argument("--out", type=Path, default=Path("results") / "plant", help="results folder (default results/plant)")
    plant.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    plant.add_argument("--connect-timeout-s", type=float, default=60.0,
                       help="wait this long for the controller's HEARTBEAT (default 60 s)")
    plant.set_defaults(handler=_plant)

    controller = sub.add_parser("controller", help="run the SQS-adaptive controller alone, over MAVLink")
    _add_side_flags(controller, DEFAULT_CONTROLLER_IDS, DEFAULT_PLANT_IDS)
    controller.add_argument("--idle-s", type=float, default=10.0,
                            help="exit after this long without a state, once states have come (default 10 s)")
    controller.add_argument("--report", help="write this side's link figures to a JSON file at exit")
    flags.add_ardusub_station_flags(controller)
    controller.set_defaults(handler=_controller)


def _link_options(args: argparse.Namespace, default_link_id: int, own: tuple[int, int], peer: tuple[int, int]):
    from ..bridge.options import LinkOptions

    ids = args.ids if args.ids is not None else own
    peer_ids = args.peer_ids if args.peer_ids is not None else peer
    return LinkOptions(url=args.link, system_id=ids[0], component_id=ids[1],
                       peer_system_id=peer_ids[0], peer_component_id=peer_ids[1],
                       signing_key_file=str(args.signing_key_file) if args.signing_key_file else None,
                       link_id=default_link_id if args.link_id is None else args.link_id,
                       tlog=str(args.tlog) if args.tlog else None)


def _plant(args: argparse.Namespace) -> int:
    from ..bridge.plant_process import run_plant

    flags.check_outputs(args)
    flags.check_autopilot_flags(args)
    experiment = flags.experiment_from(args)
    mapping = flags.mapping_from(args)
    options = flags.vehicle_options_from(args, port_file=args.port_file, connect_timeout_s=args.connect_timeout_s)
    if options.autopilot == "ardusub" and (args.ids is not None or args.peer_ids is not None):
        raise ConfigError("--ids and --peer-ids are not the emulated ArduSub's: it is SYSID_THISMAV, component 1, and "
                          "hears everyone (set SYSID_THISMAV / SYSID_MYGCS in --ardusub-params)")
    link_options = _link_options(args, 1, DEFAULT_PLANT_IDS, DEFAULT_CONTROLLER_IDS)
    # Pinned, the plant hands the CPUs it leaves to its result writer.
    writer_cpus = pin_this_process(args.cpu) if args.cpu is not None else None
    summary = run_plant(experiment, args.out, link_options, options, design=flags.design_from(args),
                        fmu_path=args.fmu, mapping=mapping, plots=not args.no_plots, progress=True,
                        ssp_path=args.ssp, writer_cpus=writer_cpus, when_stuck=flags.end_when_stuck(args.out))
    return flags.report_run(summary, args.out)


def _controller(args: argparse.Namespace) -> int:
    from ..bridge.controller_process import GenericProfile, run_controller

    flags.check_outputs(args)
    flags.check_autopilot_flags(args)
    experiment = flags.experiment_from(args)
    flags.realtime_factor_from(args)  # the factor is the vehicle's to keep; the controller only answers
    if args.cpu is not None:
        pin_this_process(args.cpu)
    if args.autopilot == "ardusub":
        from ..bridge.ardusub.station import ArduSubProfile

        station = flags.station_options_from(args)
        link_options = _link_options(args, 2, ARDUSUB_STATION_IDS, ARDUSUB_VEHICLE_IDS)
        report = run_controller(experiment, link_options, ArduSubProfile(station), design=flags.design_from(args),
                                report=args.report, port_file=args.port_file)
        print(f"controller (ArduSub, {station.input}): {report['steps']} steps driven, {report['dropped']} packets "
              f"refused; ended: {report['reason']}")
        return 0
    report = run_controller(experiment, _link_options(args, 2, DEFAULT_CONTROLLER_IDS, DEFAULT_PLANT_IDS),
                            GenericProfile(lockstep=args.realtime is None, idle_s=args.idle_s),
                            design=flags.design_from(args), report=args.report, port_file=args.port_file)
    print(f"controller: {report['steps']} steps answered, {report['dropped']} packets refused; "
          f"ended: {report['reason']}")
    return 0
