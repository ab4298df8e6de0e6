"""`sqs-cosim controller`: the SQS-adaptive controller alone, served over a MAVLink link.

It needs nothing but MAVLink from the vehicle: ODOMETRY in, HIL_ACTUATOR_CONTROLS out.
The experiment file gives it the trajectory and its own settings (nominal model, gains,
layout), as it would on a real vehicle's companion computer.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

from ..controller.offline_design import Design
from ..cosim.timebase import Timebase
from ..experiment import Experiment
from ..run_setup import make_controller, make_design
from . import messages
from .controller_link import ControllerLink
from .options import LinkOptions, write_port_file


def _stop_on_signals():
    """SIGTERM and SIGINT only note why the controller should stop (it then leaves cleanly,
    with its report); returns that note and the handlers to restore."""
    stop = {"why": ""}

    def on_signal(signum, frame):
        stop["why"] = f"terminated ({signal.Signals(signum).name})"

    return stop, {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}


def _restore(previous) -> None:
    for s, handler in previous.items():
        signal.signal(s, handler)


def _write_report(path: str, result: dict) -> None:
    """This side's figures as JSON, written atomically (the launcher merges them)."""
    tmp = f"{path}.tmp"
    Path(tmp).write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def run_controller(experiment: Experiment, link_options: LinkOptions, design: Design | None = None,
                   lockstep: bool = True, idle_s: float = 10.0, report: str | None = None,
                   port_file: str | None = None) -> dict:
    design = design if design is not None else make_design(experiment)
    controller = make_controller(experiment, design)
    link = link_options.open(messages.controller_heartbeat)
    stop, previous = _stop_on_signals()
    period_us = Timebase.from_seconds(experiment.plant_step_s, experiment.controller.dt_s).controller_period_us
    served = ControllerLink(link, controller, period_us, lockstep=lockstep, idle_s=idle_s,
                            signed=link_options.signing_key_file is not None)
    try:
        if port_file:
            write_port_file(port_file, link)
        served.serve(lambda: bool(stop["why"]))
        if stop["why"]:
            served.reason = stop["why"]
    finally:
        _restore(previous)
        result = served.report()
        link.close()
        if report:
            _write_report(report, result)
    return result


def run_ardusub_controller(experiment: Experiment, link_options: LinkOptions, station_options, *,
                           design: Design | None = None, report: str | None = None,
                           port_file: str | None = None) -> dict:
    """The controller on a (real or emulated) ArduSub's terms: `ardusub.station`. However the
    run ends the watchdog runs (neutral, release, disarm) and the report is written (also to
    `report`); an error is raised again after that."""
    from ..errors import ConfigError
    from .ardusub.station import ArduSubStation, StationStopped

    design = design if design is not None else make_design(experiment)
    vehicle = experiment.vehicle()
    if vehicle.ardusub is None:
        raise ConfigError("the experiment's vehicle file has no [ardusub] table: ArduSub's motor numbering on "
                          "it is unknown (docs/ardusub.md)")
    controller = make_controller(experiment, design)
    link = link_options.open(None)
    stop, previous = _stop_on_signals()
    period_us = Timebase.from_seconds(experiment.plant_step_s, experiment.controller.dt_s).controller_period_us
    station = ArduSubStation(link, controller, vehicle, station_options, link_options.peer_system_id, period_us,
                             experiment.duration_s, signed=link_options.signing_key_file is not None,
                             should_stop=lambda: bool(stop["why"]))
    try:
        if port_file:
            write_port_file(port_file, link)
        station.setup()
        station.arm()
        station.drive()
        if stop["why"]:
            station.reason = stop["why"]
    except StationStopped:
        station.reason = stop["why"]
    except BaseException as exc:
        station.reason = str(exc) or type(exc).__name__
        raise
    finally:
        _restore(previous)
        try:
            watchdog = station.safe_stop()
        except OSError as exc:  # the link itself failed: nothing more can be sent
            watchdog = {"error": str(exc)}
        result = station.report() | {"watchdog": watchdog}
        link.close()
        if report:
            _write_report(report, result)
    return result
