"""`sqs-cosim controller`: the SQS-adaptive controller alone, served over a MAVLink link.

It needs nothing but MAVLink from the vehicle. The experiment file gives it the trajectory and
its own settings (nominal model, gains, layout), as it would on a real vehicle's companion
computer.

One skeleton, `run_controller`, serves every profile: the design and the controller, the
link, SIGTERM/SIGINT as a clean stop, the port file, and the report however the run ends. A
`ControllerProfile` brings what is done on the link in between, as a `ControllerMode` brings
its controller slave to the run skeleton (`sqs_cosim.tracking_run`):

    GenericProfile                 ODOMETRY in, HIL_ACTUATOR_CONTROLS out (`ControllerLink`)
    ardusub.station.ArduSubProfile ArduSub's surface station: setup, arming, driving, the watchdog
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any, Callable, Protocol

from ..controller.offline_design import Design
from ..cosim.summary import write_summary
from ..cosim.timebase import Timebase
from ..experiment import Experiment
from ..run_setup import VehicleController, check_design
from . import messages
from .controller_link import ControllerLink
from .fingerprint import Exchange, Fingerprint, fingerprint
from .link import Link
from .options import LinkOptions, write_port_file


class ControllerProfile(Protocol):
    """What a profile brings to the controller process's skeleton (`run_controller`)."""

    heartbeat: Callable[[], Any] | None  # what the link sends at 1 Hz (None: the profile sends its own)
    profile: str  # the fingerprint's profile: "generic" or "ardusub" (`fingerprint`)

    def check(self, experiment: Experiment) -> None:
        """Refuse an experiment this profile cannot serve, before anything is opened."""

    def start(self, experiment: Experiment, link_options: LinkOptions, link: Link, controller, period_us: int,
              should_stop: Callable[[], bool], own: Fingerprint) -> None:
        """Take the opened link and the controller; should_stop() turns true on a signal; own:
        this side's fingerprint, for the vehicle to agree with."""

    def serve(self) -> None:
        """Until the run ends. An error is raised (the skeleton still writes the report)."""

    def stopped(self, why: str) -> None:
        """A signal ended the run: `why` is the report's reason."""

    def finish(self) -> dict[str, Any]:
        """The report, after the run however it ended (the link is still open)."""


class GenericProfile:
    """The sqs-cosim profile: each state answered by one step of the law (`ControllerLink`)."""

    heartbeat = staticmethod(messages.controller_heartbeat)
    profile = "generic"

    def __init__(self, lockstep: bool, idle_s: float | None):
        """lockstep: answer with the lockstep flag; idle_s: see `ControllerLink` (None: its default)."""
        self.lockstep = lockstep
        self.idle_s = idle_s
        self._served: ControllerLink | None = None
        self._should_stop: Callable[[], bool] = lambda: False

    def check(self, experiment: Experiment) -> None:
        pass

    def start(self, experiment: Experiment, link_options: LinkOptions, link: Link, controller, period_us: int,
              should_stop: Callable[[], bool], own: Fingerprint) -> None:
        exchange = Exchange(link, own, "controller", "plant", (link_options.peer_system_id,
                                                                link_options.peer_component_id))
        self._served = ControllerLink(link, controller, period_us, lockstep=self.lockstep, idle_s=self.idle_s,
                                      signed=link.signed, exchange=exchange)
        self._should_stop = should_stop

    def serve(self) -> None:
        try:
            self._served.serve(self._should_stop)
        except BaseException as exc:  # the report says why (a refused fingerprint, a lost link)
            self._served.reason = str(exc) or type(exc).__name__
            raise

    def stopped(self, why: str) -> None:
        self._served.reason = why

    def finish(self) -> dict[str, Any]:
        return self._served.report()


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


def run_controller(experiment: Experiment, link_options: LinkOptions, profile: ControllerProfile, *,
                   design: Design | None = None, report: str | None = None, port_file: str | None = None) -> dict:
    """Serve one run on `profile`'s terms; returns the report, also written to `report`. An
    error is raised again once the report is written. The law is a `VehicleController`: with
    `anchor = "vehicle"` placed (and designed) at the first state, its [limits] watched."""
    if design is not None:
        check_design(experiment, design)
    profile.check(experiment)
    controller = VehicleController(experiment, design)
    link = link_options.open(profile.heartbeat)
    stop, previous = _stop_on_signals()
    period_us = Timebase.from_seconds(experiment.plant_step_s, experiment.controller.dt_s).controller_period_us
    profile.start(experiment, link_options, link, controller, period_us, lambda: bool(stop["why"]),
                  fingerprint(experiment, design, profile.profile))
    try:
        if port_file:
            write_port_file(port_file, link)
        profile.serve()
        if stop["why"]:
            profile.stopped(stop["why"])
    finally:
        _restore(previous)
        result = profile.finish()
        link.close()
        if report:
            write_summary(Path(report), result)  # atomically, as summary.json: the launcher merges it
    return result
