"""Telemetry on request, as ArduSub schedules it: nothing is streamed until a ground station
asks (every SRn_* rate defaults to 0), by stream group (REQUEST_DATA_STREAM) or by message
(MAV_CMD_SET_MESSAGE_INTERVAL).

Groups of ArduSub/GCS_Mavlink.cpp, the messages this emulation sends in each:

    RAW_SENS   SCALED_PRESSURE, SCALED_PRESSURE2 (depth as pressure)
    EXT_STAT   SYS_STATUS, NAMED_VALUE_FLOAT (PilotGain and ArduSub's other named values)
    RC_CHAN    SERVO_OUTPUT_RAW, RC_CHANNELS
    RAW_CTRL   (none)
    POSITION   GLOBAL_POSITION_INT, LOCAL_POSITION_NED
    EXTRA1     ATTITUDE
    EXTRA2     VFR_HUD
    EXTRA3     SYSTEM_TIME

ATTITUDE_QUATERNION is sent only when asked for by message. From libraries/GCS_MAVLink
(GCS_Param.cpp handle_request_data_stream, GCS_Common.cpp set_message_interval and
get_interval_for_stream): a group at R Hz sends each of its messages every 1000 / R ms
(integer division, at most 60 s); start_stop = 0 sets the rate 0; MAV_DATA_STREAM_ALL sets
every group and so overwrites every interval set by message. SET_MESSAGE_INTERVAL:
interval_us -1 stops the message, 0 restores its group's interval, below 1000 is 1 ms, above
60 s is 60 s; a message the autopilot cannot send is refused (MAV_RESULT_FAILED).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

GROUPS: dict[str, tuple[int, ...]] = {
    "RAW_SENS": (mavlink2.MAVLINK_MSG_ID_SCALED_PRESSURE, mavlink2.MAVLINK_MSG_ID_SCALED_PRESSURE2),
    "EXT_STAT": (mavlink2.MAVLINK_MSG_ID_SYS_STATUS, mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT),
    "RC_CHAN": (mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, mavlink2.MAVLINK_MSG_ID_RC_CHANNELS),
    "RAW_CTRL": (),
    "POSITION": (mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    "EXTRA1": (mavlink2.MAVLINK_MSG_ID_ATTITUDE,),
    "EXTRA2": (mavlink2.MAVLINK_MSG_ID_VFR_HUD,),
    "EXTRA3": (mavlink2.MAVLINK_MSG_ID_SYSTEM_TIME,),
}
DATA_STREAMS = {
    mavlink2.MAV_DATA_STREAM_RAW_SENSORS: "RAW_SENS", mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT",
    mavlink2.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHAN", mavlink2.MAV_DATA_STREAM_RAW_CONTROLLER: "RAW_CTRL",
    mavlink2.MAV_DATA_STREAM_POSITION: "POSITION", mavlink2.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
    mavlink2.MAV_DATA_STREAM_EXTRA2: "EXTRA2", mavlink2.MAV_DATA_STREAM_EXTRA3: "EXTRA3",
}
BY_MESSAGE_ONLY = (mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
                   mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
GROUP_OF = {msgid: group for group, ids in GROUPS.items() for msgid in ids}
SENDABLE = frozenset(GROUP_OF) | frozenset(BY_MESSAGE_ONLY)


def stream_param(group: str) -> str:
    """The SR0_ parameter holding a group's rate (channel 0: the one link)."""
    return f"SR0_{group}"


def interval_for_rate(rate_hz: int) -> int:
    """get_interval_for_stream: 1000 / rate ms, 0 when the rate is 0, at most 60 s."""
    if rate_hz <= 0:
        return 0
    return min(1000 // rate_hz, 60000)


class StreamSchedule:
    """Per message: its interval (ms, 0 = not sent) and when it was last sent."""

    def __init__(self, rates: dict[str, int] | None = None):
        self.intervals: dict[int, int] = {msgid: 0 for msgid in SENDABLE}
        self._last: dict[int, int] = {}
        self.rates = {group: 0 for group in GROUPS}
        for group, rate in (rates or {}).items():
            self.set_group_rate(group, rate)

    def set_group_rate(self, group: str, rate_hz: int) -> None:
        """A group's rate, and the interval of each of its messages (initialise_message_intervals_for_stream)."""
        self.rates[group] = int(rate_hz)
        for msgid in GROUPS[group]:
            self.intervals[msgid] = interval_for_rate(int(rate_hz))

    def request_data_stream(self, stream_id: int, rate_hz: int, start: bool) -> list[str]:
        """REQUEST_DATA_STREAM; the groups it set (none for an unknown stream)."""
        rate = rate_hz if start else 0
        if stream_id == mavlink2.MAV_DATA_STREAM_ALL:
            groups = list(GROUPS)
        elif stream_id in DATA_STREAMS:
            groups = [DATA_STREAMS[stream_id]]
        else:
            return []
        for group in groups:
            self.set_group_rate(group, rate)
        return groups

    def set_message_interval(self, msgid: int, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL; the MAV_RESULT."""
        msgid = int(msgid)
        interval_us = int(interval_us)
        if msgid not in SENDABLE:
            return mavlink2.MAV_RESULT_FAILED
        if interval_us == 0:
            group = GROUP_OF.get(msgid)
            interval_ms = interval_for_rate(self.rates[group]) if group else 0
        elif interval_us == -1:
            interval_ms = 0
        elif interval_us < 1000:
            interval_ms = 1
        elif interval_us > 60_000_000:
            interval_ms = 60000
        else:
            interval_ms = interval_us // 1000
        self.intervals[msgid] = interval_ms
        return mavlink2.MAV_RESULT_ACCEPTED

    def interval_us(self, msgid: int) -> int:
        """MESSAGE_INTERVAL's answer: -1 when the message is not sent."""
        ms = self.intervals.get(int(msgid), 0)
        return ms * 1000 if ms else -1

    def due(self, now_ms: int) -> list[int]:
        """The messages to send now (each marked sent)."""
        out = []
        for msgid, interval in self.intervals.items():
            if interval and now_ms - self._last.get(msgid, -10**9) >= interval:
                self._last[msgid] = now_ms
                out.append(msgid)
        return out

    def restart(self) -> None:
        """Every stream due at once (the run's first period starts the schedule afresh)."""
        self._last.clear()
