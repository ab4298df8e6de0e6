"""How a run ends on the link, one rule for both profiles: the vehicle (the plant's
`VehicleLink`, the emulated ArduSub) sends its HEARTBEAT with system_status
MAV_STATE_POWEROFF `HEARTBEATS_SENT` times, and the controller side (`ControllerLink`, the
ArduSub station) stops once it has heard `EndOfRun.needed` of them.

Why the count depends on signing: a signed packet comes only from a holder of the key and
cannot be replayed, so one is the vehicle's word; an unsigned one can come from anyone who
knows the ids, so one packet alone must not end a run and two are needed. Three are sent so
that one can be lost either way.
"""

from __future__ import annotations

from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

POWEROFF = mavlink2.MAV_STATE_POWEROFF
HEARTBEATS_SENT = 3
REASON = "the vehicle ended the run"  # the controller side's report, however the profile


def send_end_of_run(link, vehicle_heartbeat: Callable[[int], object]) -> None:
    """Tell the controller side that the run is over. vehicle_heartbeat(system_status): the
    vehicle's own HEARTBEAT (its type, autopilot and modes) with that status."""
    message = vehicle_heartbeat(POWEROFF)
    for _ in range(HEARTBEATS_SENT):
        link.send(message)  # one datagram each, freshly packed (sequence, signature)


def says_poweroff(heartbeat) -> bool:
    return heartbeat.system_status == POWEROFF


class EndOfRun:
    """The controller side's count of the vehicle's POWEROFF heartbeats."""

    def __init__(self, signed: bool):
        self.needed = 1 if signed else 2
        self.heard = 0

    def hear(self, heartbeat) -> bool:
        """Note one of the vehicle's heartbeats; True once the run is over."""
        if says_poweroff(heartbeat):
            self.heard += 1
        return self.over

    @property
    def over(self) -> bool:
        return self.heard >= self.needed
