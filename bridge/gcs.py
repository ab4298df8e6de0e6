"""The ground-station stream of the plant: HEARTBEAT at 1 Hz (a submarine), and
ATTITUDE_QUATERNION, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD and ODOMETRY
at `rate_hz` of wall time; SYS_STATUS, HOME_POSITION and GPS_GLOBAL_ORIGIN once a second.
GLOBAL_POSITION_INT places the local NED frame at `origin` (latitude, longitude, altitude of
the surface), which is where QGroundControl puts the vehicle on its map and what mavsdk's
position() and heading() report.

It never slows the lockstep loop: the state is only offered (a clock comparison when it
is not yet time), sends are non-blocking and a full socket drops the sample (counted).
Messages are stamped with simulated time (time_boot_ms = time_usec / 1000), so what a
GCS shows can be matched to result.csv. COMMAND_LONGs from the GCS (a GCS asks for message
rates, versions, ...) are answered with COMMAND_ACK UNSUPPORTED, so it does not wait on us,
except a request for HOME_POSITION or GPS_GLOBAL_ORIGIN (MAV_CMD_REQUEST_MESSAGE,
MAV_CMD_GET_HOME_POSITION), which is answered with the message and ACCEPTED.
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as mavlink2

from . import messages
from .link import Link

_ONCE_A_SECOND_S = 1.0
_ORIGIN_MESSAGES = (mavlink2.MAVLINK_MSG_ID_HOME_POSITION, mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)


class GcsStream:
    def __init__(self, link: Link, rate_hz: float = 10.0, origin: messages.GeoOrigin | None = None):
        if not rate_hz > 0:
            raise ValueError("the GCS rate must be positive")
        self.link = link
        self.origin = origin if origin is not None else messages.DEFAULT_ORIGIN
        self._next_status = 0.0
        self.period_s = 1.0 / rate_hz
        self.rate_hz = rate_hz
        self._next = 0.0
        self.samples_sent = 0
        self.commands_answered = 0

    def offer(self, state, euler) -> None:
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self.period_s
        self.link.heartbeat_due(now)
        ms = state.time_usec // 1000
        local = messages.local_position_ned(ms, state, euler)
        position = state.position_ned_m
        velocity = (local.vx, local.vy, local.vz)
        self.link.send(messages.attitude_quaternion(ms, state))
        self.link.send(messages.attitude(ms, euler, state.rates_body_rad_s))
        self.link.send(local)
        self.link.send(messages.global_position_int(ms, self.origin, position, velocity, euler[2]))
        # VFR_HUD: speed over ground, heading, no throttle of its own (0), altitude of the surface less the depth
        self.link.send(messages.vfr_hud(math.hypot(velocity[0], velocity[1]),
                                        math.degrees(messages.wrap_2pi(float(euler[2]))), 0,
                                        self.origin.altitude_m - position[2], -velocity[2]))
        self.link.send(messages.odometry(state))
        if now >= self._next_status:
            self._next_status = now + _ONCE_A_SECOND_S
            self.link.send(messages.sys_status(), messages.home_position(self.origin, state.time_usec),
                           messages.gps_global_origin(self.origin, state.time_usec))
        self.samples_sent += 1
        self._answer()

    def _answer(self) -> None:
        for message, source in self.link.receive(0.0):
            if message.get_msgId() == mavlink2.MAVLINK_MSG_ID_COMMAND_LONG \
                    and message.target_system in (0, self.link.system_id):
                self.link.follow(source)  # a listening GCS port answers the station that asked
                result = mavlink2.MAV_RESULT_UNSUPPORTED
                wanted = {mavlink2.MAV_CMD_GET_HOME_POSITION: mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
                          mavlink2.MAV_CMD_REQUEST_MESSAGE: int(message.param1)}.get(message.command)
                if wanted in _ORIGIN_MESSAGES:
                    self.link.send(messages.home_position(self.origin) if wanted == _ORIGIN_MESSAGES[0]
                                   else messages.gps_global_origin(self.origin))
                    result = mavlink2.MAV_RESULT_ACCEPTED
                self.link.send(messages.command_ack(message.command, result,
                                                    message.get_srcSystem(), message.get_srcComponent()))
                self.commands_answered += 1

    def idle(self) -> None:
        """Between runs of offers (waiting for the controller): heartbeat and answers."""
        self.link.heartbeat_due()
        self._answer()

    def report(self) -> dict:
        return dict(url=self.link.transport.endpoint.url, rate_hz=self.rate_hz, samples_sent=self.samples_sent,
                    commands_answered=self.commands_answered, **self.link.counters_dict())

    def close(self) -> None:
        self.link.close()
