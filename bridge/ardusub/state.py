"""The controller's 12-state from what ArduSub streams: ATTITUDE (#30) and LOCAL_POSITION_NED (#32).

eta = (x, y, z, roll, pitch, yaw) with roll and yaw unwrapped across +-pi (ArduSub sends yaw
in [-pi, pi]); nu = (u, v, w, p, q, r) with the body velocities R(roll, pitch, yaw)^T times
LOCAL_POSITION_NED's NED velocity, and the body rates of ATTITUDE. Time is the vehicle's:
each message carries time_boot_ms, and a state is the newest ATTITUDE with the newest
LOCAL_POSITION_NED when their stamps are at most `max_skew_ms` apart (ArduSub streams them in
different groups, so on a real vehicle they need not share a stamp). A stamp older than one
already taken is stale and dropped; a message with a value that is not finite is dropped.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from ...cosim.state_codec import AngleUnwrapper
from ...vehicle.kinematics import rotation_body_to_ned

ATTITUDE = mavlink2.MAVLINK_MSG_ID_ATTITUDE
LOCAL_POSITION_NED = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED


@dataclasses.dataclass
class StateCounters:
    attitudes: int = 0
    positions: int = 0
    stale: int = 0           # older than the newest of its kind
    non_finite: int = 0
    skewed: int = 0          # newest pair further apart than max_skew_ms
    states: int = 0          # states handed to the law


class StateAssembler:
    def __init__(self, max_skew_ms: int = 50):
        self.max_skew_ms = max_skew_ms
        self.counters = StateCounters()
        self.attitude: tuple | None = None    # (time_boot_ms, roll, pitch, yaw, p, q, r)
        self.position: tuple | None = None    # (time_boot_ms, x, y, z, vx, vy, vz)
        self.newest_ms = -1                   # the vehicle's newest time in either
        self._taken_ms = -1
        self._mark: int | None = None
        self.first_after_mark: int | None = None
        self._unwrapper = AngleUnwrapper()

    def add(self, message) -> bool:
        """Take an ATTITUDE or LOCAL_POSITION_NED; True when it was one of them and usable."""
        msgid = message.get_msgId()
        if msgid == ATTITUDE:
            values = (message.time_boot_ms, message.roll, message.pitch, message.yaw, message.rollspeed,
                      message.pitchspeed, message.yawspeed)
            self.counters.attitudes += 1
            previous = self.attitude
        elif msgid == LOCAL_POSITION_NED:
            values = (message.time_boot_ms, message.x, message.y, message.z, message.vx, message.vy, message.vz)
            self.counters.positions += 1
            previous = self.position
        else:
            return False
        if not math.isfinite(sum(values[1:])):
            self.counters.non_finite += 1
            return False
        if previous is not None and values[0] < previous[0]:
            self.counters.stale += 1
            return False
        if msgid == ATTITUDE:
            self.attitude = values
        else:
            self.position = values
        self.newest_ms = max(self.newest_ms, values[0])
        if self._mark is not None and self.first_after_mark is None and values[0] > self._mark:
            self.first_after_mark = values[0]
        return True

    def missing(self) -> list[str]:
        """The streams not seen yet."""
        return [name for name, value in (("ATTITUDE", self.attitude), ("LOCAL_POSITION_NED", self.position))
                if value is None]

    def age_ms(self) -> int | None:
        """How far behind the vehicle's newest time the older of the pair is (None: no pair yet)."""
        if self.attitude is None or self.position is None:
            return None
        return self.newest_ms - min(self.attitude[0], self.position[0])

    def mark(self, newest_ms: int) -> None:
        """Take no state stamped at or before newest_ms (what came before an event, e.g. the
        arming ACK); `first_after_mark` becomes the first stamp after it, even if the state it
        belongs to is never taken (a newer one came before the controller looked)."""
        self._taken_ms = max(self._taken_ms, newest_ms)
        self._mark = newest_ms
        self.first_after_mark = None
        for value in (self.attitude, self.position):
            if value is not None and value[0] > newest_ms:
                self.first_after_mark = min(value[0], self.first_after_mark or value[0])

    def take(self):
        """(stamp_ms, eta, nu) of a pair not taken before, or None."""
        a, p = self.attitude, self.position
        if a is None or p is None:
            return None
        stamp = max(a[0], p[0])
        if stamp <= self._taken_ms:
            return None
        if abs(a[0] - p[0]) > self.max_skew_ms:
            self.counters.skewed += 1
            return None
        self._taken_ms = stamp
        roll, pitch, yaw = self._unwrapper.unwrap(a[1:4])
        velocity_body = rotation_body_to_ned(roll, pitch, yaw).T @ np.array(p[4:7], dtype=float)
        eta = np.array([p[1], p[2], p[3], roll, pitch, yaw], dtype=float)
        nu = np.array([*velocity_body.tolist(), a[4], a[5], a[6]], dtype=float)
        self.counters.states += 1
        return stamp, eta, nu
