"""What crosses the plant-controller link, independent of transport.

MAVLink's ODOMETRY (#331) carries position, attitude quaternion, body velocities and body
rates as float32, and HIL_ACTUATOR_CONTROLS (#93) carries the commands as float32. These
pure functions apply that quantization; the in-process mode calls them too, which is what
makes its trajectory bit-identical to a MAVLink lockstep run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from sqs_cosim.vehicle.kinematics import quaternion_to_euler

TWO_PI = 2.0 * math.pi


@dataclasses.dataclass(frozen=True)
class StateMessage:
    """The vehicle state as the link carries it (every array float32)."""

    time_usec: int
    position_ned_m: np.ndarray
    quaternion_wxyz: np.ndarray
    velocity_body_m_s: np.ndarray
    rates_body_rad_s: np.ndarray


def encode_state(time_usec: int, position_ned_m, quaternion_wxyz, nu) -> StateMessage:
    # One float32 buffer, four views: the conversion is one array assignment per field.
    buffer = np.empty(13, dtype=np.float32)
    buffer[0:3] = position_ned_m
    buffer[3:7] = quaternion_wxyz
    buffer[7:13] = nu
    return StateMessage(
        time_usec=int(time_usec),
        position_ned_m=buffer[0:3],
        quaternion_wxyz=buffer[3:7],
        velocity_body_m_s=buffer[7:10],
        rates_body_rad_s=buffer[10:13],
    )


class AngleUnwrapper:
    """Makes roll and yaw continuous across the +-pi cut of the quaternion's Euler angles
    (pitch from asin never wraps). The first call passes its angles through."""

    def __init__(self) -> None:
        self._previous: np.ndarray | None = None

    def unwrap(self, angles) -> list[float]:
        phi, theta, psi = (float(a) for a in angles)
        if self._previous is not None:
            phi += TWO_PI * round((self._previous[0] - phi) / TWO_PI)
            psi += TWO_PI * round((self._previous[2] - psi) / TWO_PI)
        self._previous = (phi, theta, psi)
        return [phi, theta, psi]


def decode_state(message: StateMessage, unwrapper: AngleUnwrapper) -> tuple[np.ndarray, np.ndarray]:
    """eta (3-2-1 Euler angles, roll and yaw unwrapped) and nu in float64."""
    euler = unwrapper.unwrap(quaternion_to_euler(message.quaternion_wxyz.tolist()))
    eta = np.array(message.position_ned_m.tolist() + euler)
    nu = np.array(message.velocity_body_m_s.tolist() + message.rates_body_rad_s.tolist())
    return eta, nu


def quantize_commands(commands) -> np.ndarray:
    """Thruster commands as they arrive over the link (float32), back in float64."""
    return np.asarray(commands, dtype=np.float32).astype(float)
