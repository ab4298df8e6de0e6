"""A SITL-side client of the JSON physics link, written from ArduPilot's libraries/SITL/SIM_JSON.cpp
and SIM_JSON.h (not from our server): it sends servo packets as JSON::output_servos does and
reads the replies as JSON::recv_fdm and parse_sensors do, so a test that passes with it is a
statement about the wire as SITL sees it.

What it takes from the source:
- the packet: struct servo_packet_16 / servo_packet_32 (magic 18458 / 29569, uint16 frame_rate,
  uint32 frame_count, uint16 pwm[16 / 32]), sent as the struct's bytes (x86: little-endian);
- frame_counter: starts at 0, +1 after each reply that parsed (recv_fdm's frame_counter++), the
  same packet sent again when no reply comes (the resend);
- the reply: the older parser turns every '\\n' of the buffer into NUL and parses the text
  between the last two (so a reply needs a newline before and after it); the newer one ends a
  packet at its datagram. Both are applied, and the keys SIM_JSON.h marks required checked:
  timestamp, imu.gyro, imu.accel_body, velocity, with attitude or quaternion;
- SITL's clock: time advances by the timestamps' differences (recv_fdm: deltat =
  timestamp - last_timestamp_s; a timestamp that goes back is "physics reset", deltat 0).
Sockets on 127.0.0.1 only, every wait bounded.
"""

from __future__ import annotations

import json
import socket
import struct

REQUIRED = (("", "timestamp"), ("imu", "gyro"), ("imu", "accel_body"), ("", "velocity"))


class SitlJsonClient:
    def __init__(self, port: int, frame_rate_hz: int = 400, channels: int = 16, timeout_s: float = 5.0):
        self.address = ("127.0.0.1", port)
        self.frame_rate_hz = frame_rate_hz
        self.channels = channels
        self.frame_counter = 0
        self.last_timestamp_s = 0.0
        self.time_us = 0  # SITL's clock, as recv_fdm advances it
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(timeout_s)
        self._buffer = b""  # the older parser's sensor_buffer
        self.last_packet: bytes | None = None

    def packet(self, pwm, frame_count: int | None = None) -> bytes:
        """servo_packet_16 (or _32) as output_servos fills it."""
        pwm = list(pwm) + [0] * (self.channels - len(pwm))
        magic = 18458 if self.channels == 16 else 29569
        count = self.frame_counter if frame_count is None else frame_count
        return struct.pack(f"<HHI{self.channels}H", magic, self.frame_rate_hz, count, *pwm)

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.address)

    def step(self, pwm) -> dict:
        """One JSON::update: send the servos, block for the reply, count the frame."""
        self.last_packet = self.packet(pwm)
        self.send_raw(self.last_packet)
        return self._receive()

    def resend(self) -> dict:
        """What recv_fdm does after a second without a reply: the same packet again."""
        self.send_raw(self.last_packet)
        return self._receive(count=False)

    def restart(self) -> None:
        """A new SITL process: its frame_counter and last timestamp start from zero again."""
        self.frame_counter = 0
        self.last_timestamp_s = 0.0

    def receive_raw(self) -> bytes:
        data, _ = self.sock.recvfrom(65000)
        return data

    def _receive(self, count: bool = True) -> dict:
        data = self.receive_raw()
        state = parse_reply(data)
        older = older_parser_text(self._buffer + data)
        assert older is not None and json.loads(older) == state, "the older parser would not read this reply"
        self._buffer = b""
        deltat = 0.0 if state["timestamp"] < self.last_timestamp_s else state["timestamp"] - self.last_timestamp_s
        self.time_us += round(deltat * 1e6)
        self.last_timestamp_s = state["timestamp"]
        if count:
            self.frame_counter += 1
        state["_raw"] = data
        return state

    def close(self) -> None:
        self.sock.close()


def older_parser_text(buffer: bytes) -> str | None:
    """The text recv_fdm's older parser takes: newlines become NUL, then the text between the
    last NUL and the one before it (None when there are not two)."""
    text = buffer.replace(b"\n", b"\0")
    last = text.rfind(b"\0")
    if last <= 0:
        return None
    first = text.rfind(b"\0", 0, last)
    if first < 0:
        return None
    return text[first + 1:last].decode("ascii")


def parse_reply(data: bytes) -> dict:
    """A reply as the newer parser takes a datagram, holding SIM_JSON.h's required keys."""
    text = data.decode("ascii")
    assert text.startswith("\n") and text.endswith("\n"), "a reply is preceded and followed by a newline"
    state = json.loads(text)
    for section, key in REQUIRED:
        holder = state[section] if section else state
        assert key in holder, f"missing {section + '.' if section else ''}{key}"
    assert "quaternion" in state or "attitude" in state
    for path in ("timestamp",):
        assert isinstance(state[path], float)
    for section, key in REQUIRED[1:] + (("", "position"), ("", "quaternion")):
        values = (state[section] if section else state)[key]
        assert len(values) == (4 if key == "quaternion" else 3) and all(isinstance(v, float) for v in values)
    return state
