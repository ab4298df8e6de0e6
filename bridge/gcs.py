"""The ground-station stream of the plant: HEARTBEAT at 1 Hz (a submarine), and
ATTITUDE_QUATERNION, LOCAL_POSITION_NED and ODOMETRY at `rate_hz` of wall time.

It never slows the lockstep loop: the state is only offered (a clock comparison when it
is not yet time), sends are non-blocking and a full socket drops the sample (counted).
Messages are stamped with simulated time (time_boot_ms = time_usec / 1000), so what a
GCS shows can be matched to result.csv. COMMAND_LONGs from the GCS (a GCS asks for message
rates, versions, ...) are answered with COMMAND_ACK UNSUPPORTED, so it does not wait on us.
"""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import common as mavlink2

from . import messages
from .link import Link


class GcsStream:
    def __init__(self, link: Link, rate_hz: float = 10.0):
        if not rate_hz > 0:
            raise ValueError("the GCS rate must be positive")
        self.link = link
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
        self.link.send(messages.attitude_quaternion(ms, state))
        self.link.send(messages.local_position_ned(ms, state, euler))
        self.link.send(messages.odometry(state))
        self.samples_sent += 1
        self._answer()

    def _answer(self) -> None:
        for message, source in self.link.receive(0.0):
            if message.get_msgId() == mavlink2.MAVLINK_MSG_ID_COMMAND_LONG \
                    and message.target_system in (0, self.link.system_id):
                self.link.follow(source)  # a listening GCS port answers the station that asked
                self.link.send(messages.command_ack(message.command, mavlink2.MAV_RESULT_UNSUPPORTED,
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
