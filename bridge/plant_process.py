"""`sqs-cosim plant`: the plant FMU and the master, with the controller across a MAVLink link.

The run is the one skeleton of every mode (`sqs_cosim.tracking_run.run_tracking`); this
module supplies only its controller slave, `VehicleLinkMode` (`vehicle_mode` picks it or the
emulated ArduSub): the vehicle's end of the link
and the proxy that stands for the remote controller in lockstep or in real time. The results
folder is therefore the in-process mode's, with `mode` = "mavlink-lockstep" or
"mavlink-realtime" and a `link` section: the endpoint, signing, and what the link sent,
received, re-sent and refused (in real time also the failsafe figures).
"""

from __future__ import annotations

from typing import Any

from ..controller.offline_design import Design
from ..cosim.execution import Outcome
from ..cosim.timebase import Timebase
from ..experiment import Experiment
from . import messages
from .fingerprint import Exchange, fingerprint
from .gcs import GcsStream
from .link import Link
from .link_summary import link_summary, remote_controller_summary
from .options import LinkOptions, VehicleOptions, write_port_file
from .transport import open_transport
from .vehicle_link import LockstepControllerProxy, RealtimeControllerProxy, VehicleLink

PROFILE = "generic"


class VehicleLinkMode:
    """The controller slave of the MAVLink modes: the remote controller behind the link."""

    def __init__(self, link_options: LinkOptions, options: VehicleOptions, given_design: Design | None = None):
        """given_design: the --design file's, which the fingerprint compares (None: each side
        designs from the experiment, which the fingerprint holds equal)."""
        self.link_options = link_options
        self.options = options
        self.given_design = given_design
        self.name = "mavlink-realtime" if options.realtime else "mavlink-lockstep"
        self._link: Link | None = None
        self._gcs: GcsStream | None = None
        self._vehicle: VehicleLink | None = None
        self._proxy = None
        self._connected = False

    def open(self) -> None:
        self._link = self.link_options.open(messages.vehicle_heartbeat)
        if self.options.gcs:
            gcs_link = Link(open_transport(self.options.gcs), self.link_options.system_id,
                            self.link_options.component_id, None, heartbeat=messages.vehicle_heartbeat)
            self._gcs = GcsStream(gcs_link, self.options.gcs_rate_hz, self.options.origin)
        self._vehicle = VehicleLink(self._link, self._gcs)

    def connect(self, experiment: Experiment, design: Design, timebase: Timebase):
        options = self.options
        if options.port_file:  # only now, with the results folder written, may the controller come
            write_port_file(options.port_file, self._link)
        if options.realtime:
            self._proxy = RealtimeControllerProxy(self._vehicle, timebase.controller_period_us,
                                                  options.timeout_ms, options.loss_s)
        else:
            self._proxy = LockstepControllerProxy(self._vehicle, options.retry_ms, options.max_retries)
        own = fingerprint(experiment, self.given_design, PROFILE)
        peer_ids = next(iter(self._link.peers))
        self._vehicle.wait_for_controller(options.connect_timeout_s,
                                          Exchange(self._link, own, "plant", "controller", peer_ids))
        self._connected = True
        return self._proxy

    def finish(self, outcome: Outcome) -> dict[str, Any]:
        output = self._proxy.last_output if self._proxy is not None else None
        if self._connected:
            self._vehicle.finish()  # tells the controller the run is over
        return (link_summary(self.link_options.url, self.link_options.signing_key_file, self._vehicle.report())
                | remote_controller_summary(output.theta_hat if output is not None else None))

    def close(self) -> None:
        if self._link is not None:
            self._link.close()
        if self._gcs is not None:
            self._gcs.close()


def vehicle_mode(link_options: LinkOptions, options: VehicleOptions, experiment: Experiment,
                 given_design: Design | None = None):
    """The plant side's controller mode: the link to a controller process (`VehicleLinkMode`),
    or with options.autopilot "ardusub" an emulated ArduSub (`ardusub.vehicle.ArduSubMode`).
    The master paces it at `options.pacing`."""
    if options.autopilot == "ardusub":
        from .ardusub.vehicle import ArduSubMode

        return ArduSubMode(link_options, options, experiment.vehicle(), given_design=given_design)
    return VehicleLinkMode(link_options, options, given_design)
