"""ArduPilot SITL's JSON physics link, the wire alone: pure functions, no sockets.

Read at the ArduPilot sources (github.com/ArduPilot/ardupilot; none of their code is used):
libraries/SITL/SIM_JSON.h and SIM_JSON.cpp (the packets, the parser, the lockstep),
libraries/SITL/examples/JSON/readme.md and pybullet/robot.py (a physics backend),
libraries/SITL/SIM_Aircraft.cpp (update_position, fill_fdm) and libraries/AP_Baro/
AP_Baro_SITL.cpp with AP_Baro's SimpleUnderWaterAtmosphere (ArduSub's water barometer).

SITL -> physics, one UDP datagram per frame, little-endian, no padding (SIM_JSON.h
servo_packet_16 / servo_packet_32): uint16 magic (18458 for 16 channels, 29569 for 32, when
SRV_Channels::have_32_channels()), uint16 frame_rate (SITL's rate_hz), uint32 frame_count,
uint16 pwm[16 or 32] in microseconds: 40 or 72 bytes. frame_count starts at 0 and grows by one
per accepted reply (JSON::recv_fdm); SITL re-sends the same packet after about 1 s without a
reply ("No JSON sensor message received, resending servos"), and a restarted SITL starts at 0
again (readme.md: "This count will be reset when SITL is re-started").

Physics -> SITL, one JSON object per frame, sent to the address the servo packet came from.
Older parsers take the text between the buffer's last two newlines (so the object is preceded
and followed by "\\n": a reply without the leading one is lost at the start), newer ones end a
packet at its datagram; both find keys by name, in any order, and read arrays of plain numbers
(so no NaN: the newer parser rejects a packet holding one). We send compact JSON (no space
after ':' or ','): the older parser's sscanf("[%f, %f, %f]") reads it.
"""

from __future__ import annotations

import json
import math
import struct
from typing import NamedTuple, Sequence

import numpy as np

from ...cosim.timebase import US_PER_S
from ...vehicle.kinematics import STANDARD_GRAVITY_M_S2  # GRAVITY_MSS

MAGIC_16 = 18458
MAGIC_32 = 29569
SERVO_HEADER = struct.Struct("<HHI")          # magic, frame_rate, frame_count
PACKET_CHANNELS = {MAGIC_16: 16, MAGIC_32: 32}
PACKET_SIZES = {magic: SERVO_HEADER.size + 2 * n for magic, n in PACKET_CHANNELS.items()}  # 40, 72
DEFAULT_PORT = 9002                           # SIM_JSON.h control_port: where SITL sends
DEFAULT_BIND = "127.0.0.1"                    # loopback, unless the bind address is given
# SITL's frame rate (SIM_RATE_HZ) that our parameter file sets and the plant steps at: ArduSub's
# main loop rate (ArduSub/config.h MAIN_LOOP_RATE 400), the lowest SITL should run at
# (examples/JSON/readme.md: keep SIM_RATE_HZ above the vehicle's loop rate), 2500 us a frame.
DEFAULT_FRAME_RATE_HZ = 400
# ArduSub SITL's water barometer reads depth = -(home altitude - position.down): home must be at
# sea level for its depth to be our position.down (`sitl_water_pressure_pa`).
HOME_ALTITUDE_M = 0.0
# SITL re-tunes its rate_hz to 1/dt of our timestamps, then pulls it back by at most 1 Hz per
# frame towards SIM_RATE_HZ (JSON::update: constrain_float(loop_rate_hz, rate_hz-1, rate_hz+1)),
# and the packet carries it truncated to uint16: a rate within this of ours is ours.
FRAME_RATE_TOLERANCE_HZ = 1

# Why a datagram is not a servo packet (the summary counts each).
SHORT, LONG, WRONG_MAGIC = "short", "long", "wrong_magic"
MALFORMED_KINDS = (SHORT, LONG, WRONG_MAGIC)
# What an accepted frame is, against the last one (`frame_kind`).
FIRST, NEXT, RESEND, RESTART = "first", "next", "resend", "restart"


class ServoFrame(NamedTuple):
    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]  # servo outputs 1.., 16 or 32 of them


def packet_problem(data: bytes) -> str | None:
    """Why `data` is not one of SITL's servo packets (SHORT, LONG, WRONG_MAGIC), or None."""
    if len(data) < 2:
        return SHORT
    magic = int.from_bytes(data[:2], "little")
    if magic not in PACKET_SIZES:
        return WRONG_MAGIC
    size = PACKET_SIZES[magic]
    return SHORT if len(data) < size else LONG if len(data) > size else None


def decode_servo_packet(data: bytes) -> ServoFrame:
    """The frame of a servo packet that `packet_problem` passed."""
    magic, frame_rate, frame_count = SERVO_HEADER.unpack_from(data)
    pwm = struct.unpack_from(f"<{PACKET_CHANNELS[magic]}H", data, SERVO_HEADER.size)
    return ServoFrame(frame_rate, frame_count, pwm)


def encode_servo_packet(frame_rate_hz: int, frame_count: int, pwm_us: Sequence[int]) -> bytes:
    """A servo packet as SITL sends it (16 channels: magic 18458; 32: 29569)."""
    magic = {16: MAGIC_16, 32: MAGIC_32}[len(pwm_us)]
    return SERVO_HEADER.pack(magic, frame_rate_hz, frame_count) + struct.pack(f"<{len(pwm_us)}H", *pwm_us)


def frame_kind(frame_count: int, last_count: int | None) -> tuple[str, int]:
    """(kind, frames missed) of a frame after the last accepted one: FIRST, NEXT (missed > 0
    when counts were skipped), RESEND (the same count: SITL got no reply and sent it again) or
    RESTART (the count went back: SITL started again)."""
    if last_count is None:
        return FIRST, 0
    if frame_count == last_count:
        return RESEND, 0
    if frame_count < last_count:
        return RESTART, 0
    return NEXT, frame_count - last_count - 1


def frame_period_us(frame_rate_hz: float) -> int | None:
    """The frame's step in whole microseconds, or None when 1/frame_rate is not a whole number
    of them (1200 Hz, SITL's default SIM_RATE_HZ, is 833.33 us): the plant's time is integer
    microseconds (`cosim.timebase`), and SITL's clock follows our timestamps exactly."""
    if not frame_rate_hz > 0:
        return None
    period_us = US_PER_S / frame_rate_hz
    return round(period_us) if period_us == round(period_us) else None


def rate_not_whole_us(rate_hz: float, where: str) -> str:
    """The one line that refuses a frame rate `frame_period_us` cannot step."""
    return (f"{where} {rate_hz:g} Hz is a frame of {US_PER_S / rate_hz:.3f} us, which the plant cannot step in "
            f"whole microseconds: choose a rate that divides 1000000 (SITL's SIM_RATE_HZ; "
            f"{DEFAULT_FRAME_RATE_HZ} by default, as `sqs-cosim ardusub-params` writes it)")


def rate_matches(frame_rate_hz: int, ours_hz: float) -> bool:
    return abs(frame_rate_hz - ours_hz) <= FRAME_RATE_TOLERANCE_HZ


class PhysicsState(NamedTuple):
    """One reply: SI units, NED world, FRD body (what SIM_JSON.cpp's keytable reads)."""

    timestamp_s: float                 # physics time
    gyro_rad_s: Sequence[float]        # body rates p, q, r
    accel_body_m_s2: Sequence[float]   # specific force (acceleration minus gravity), body axes
    position_ned_m: Sequence[float]    # from home
    velocity_ned_m_s: Sequence[float]
    quaternion_wxyz: Sequence[float]   # body -> NED


def _numbers(values: Sequence[float], key: str) -> list[float]:
    out = [float(v) for v in values]
    for v in out:
        if not math.isfinite(v):  # SITL cannot read NaN (the newer parser rejects the packet)
            raise ValueError(f"{key} is not finite: {out}")
    return out


def encode_reply(state: PhysicsState) -> bytes:
    """The JSON line of one frame, framed by "\\n" on both sides (readme.md: "preceded by and
    terminated with"; the older parser needs the first). `velocity` comes after every other
    key that could contain it as a prefix (SIM_JSON.cpp finds keys with strstr)."""
    body = {
        "timestamp": float(state.timestamp_s),
        "imu": {"gyro": _numbers(state.gyro_rad_s, "imu.gyro"),
                "accel_body": _numbers(state.accel_body_m_s2, "imu.accel_body")},
        "position": _numbers(state.position_ned_m, "position"),
        "quaternion": _numbers(state.quaternion_wxyz, "quaternion"),
        "velocity": _numbers(state.velocity_ned_m_s, "velocity"),
    }
    return ("\n" + json.dumps(body, separators=(",", ":"), allow_nan=False) + "\n").encode("ascii")


# -- depth: what ArduSub SITL's water barometer makes of our position ------------------------

SSL_AIR_PRESSURE_PA = 101325.0   # AP_Math's SSL_AIR_PRESSURE
SEA_DENSITY_G_CM3 = 1.024        # AP_Baro::SimpleUnderWaterAtmosphere's seaDensity


def sitl_altitude_m(position_down_m: float, home_altitude_m: float) -> float:
    """The altitude above sea level SITL simulates: Aircraft::update_position sets location.alt
    (integer centimetres, truncated) = home.alt - position.down * 100, and fill_fdm gives
    altitude = location.alt / 100 to AP_Baro_SITL."""
    home_cm = round(home_altitude_m * 100.0)
    return math.trunc(home_cm - position_down_m * 100.0) / 100.0


def sitl_water_pressure_pa(position_down_m: float, home_altitude_m: float = HOME_ALTITUDE_M) -> float:
    """The pressure ArduSub SITL's barometer reads (AP_Baro_SITL: for ArduSub a water baro at
    depth -altitude; SimpleUnderWaterAtmosphere: P = P0 + rho g depth with rho = 1024 kg/m3).
    With home at 584 m (sim_vehicle.py's default) it is negative: ArduSub believes it is 584 m
    above the water and its depth does not follow the vehicle. Home must be at altitude 0."""
    depth_m = -sitl_altitude_m(position_down_m, home_altitude_m)
    return SSL_AIR_PRESSURE_PA + SEA_DENSITY_G_CM3 * 1e3 * STANDARD_GRAVITY_M_S2 * depth_m


def finite_difference_accel(velocity_ned_m_s: np.ndarray, previous_ned_m_s: np.ndarray | None,
                            dt_s: float) -> np.ndarray:
    """NED acceleration as the backward difference of the velocity over one frame (as
    robot.py does): it is the mean acceleration over the frame, so it lags the true one by
    half a frame; the first frame (no previous velocity) reads zero."""
    if previous_ned_m_s is None:
        return np.zeros(3)
    return (np.asarray(velocity_ned_m_s, dtype=float) - previous_ned_m_s) / dt_s
