"""What crosses the plant-controller link, independent of transport.

MAVLink's ODOMETRY (#331) carries position, attitude quaternion, body velocities and body
rates as float32, and HIL_ACTUATOR_CONTROLS (#93) carries the commands as float32. These
pure functions apply that quantization; the in-process mode calls them too, which is what
makes its trajectory bit-identical to a MAVLink lockstep run.

The rounding is struct's 'f' (to nearest, ties to even: what a float32 cast does) and the
values stay Python floats, each exact in float32, so packing them for the link is exact
too. A finite value beyond float32's range becomes +-inf, as a float32 cast makes it
(struct alone would raise), so a diverging state still reaches the controller's check
for non-finite states.
"""

from __future__ import annotations

import functools
import math
import struct
from typing import NamedTuple

import numpy as np

from ..vehicle.kinematics import euler_angles, unwrap_to

_ONE = struct.Struct("<f")


def to_float32(values) -> tuple[float, ...]:
    """values (a sequence or array of floats) rounded to float32, as Python floats; +-inf
    beyond float32's range."""
    if isinstance(values, np.ndarray):  # struct takes Python floats faster than numpy scalars
        values = values.tolist()
    layout = float32_layout(len(values))
    try:
        return layout.unpack(layout.pack(*values))
    except OverflowError:  # only when a value rounds beyond float32's range: per value, then
        return tuple(map(_one_to_float32, values))


@functools.lru_cache(maxsize=None)
def float32_layout(n: int) -> struct.Struct:
    """The struct of n little-endian float32 (one per n, made once)."""
    return struct.Struct(f"<{n}f")


def _one_to_float32(value: float) -> float:
    try:
        return _ONE.unpack(_ONE.pack(value))[0]
    except OverflowError:
        return math.copysign(math.inf, value)


class StateMessage(NamedTuple):
    """The vehicle state as the link carries it: the stamp and 13 float32-exact floats in
    ODOMETRY's order (position NED, quaternion w x y z, body velocities, body rates)."""

    time_usec: int
    values: tuple[float, ...]

    @property
    def position_ned_m(self) -> tuple[float, ...]:
        return self.values[0:3]

    @property
    def quaternion_wxyz(self) -> tuple[float, ...]:
        return self.values[3:7]

    @property
    def velocity_body_m_s(self) -> tuple[float, ...]:
        return self.values[7:10]

    @property
    def rates_body_rad_s(self) -> tuple[float, ...]:
        return self.values[10:13]


def encode_state(time_usec: int, position_ned_m, quaternion_wxyz, nu) -> StateMessage:
    try:
        values = (*position_ned_m.tolist(), *quaternion_wxyz.tolist(), *nu.tolist())
    except AttributeError:  # sequences rather than arrays
        values = (*position_ned_m, *quaternion_wxyz, *nu)
    rounded = to_float32(values)
    # tuple.__new__ builds the NamedTuple without its Python-level __new__ (once per step)
    return tuple.__new__(StateMessage, (int(time_usec), rounded))


class AngleUnwrapper:
    """Makes roll and yaw continuous across the +-pi cut of the quaternion's Euler angles
    (pitch from asin never wraps). The first call passes its angles through."""

    def __init__(self) -> None:
        self._previous: tuple[float, float, float] | None = None

    def unwrap(self, angles) -> list[float]:
        phi, theta, psi = map(float, angles)
        if self._previous is not None:
            phi = unwrap_to(phi, self._previous[0])
            psi = unwrap_to(psi, self._previous[2])
        self._previous = (phi, theta, psi)
        return [phi, theta, psi]


def decode_state(message: StateMessage, unwrapper: AngleUnwrapper) -> tuple[np.ndarray, np.ndarray]:
    """eta (3-2-1 Euler angles, roll and yaw unwrapped) and nu in float64."""
    values = message.values
    euler = unwrapper.unwrap(euler_angles(*values[3:7]))
    return np.array([*values[0:3], *euler]), np.array(values[7:13])


def quantize_commands(commands) -> np.ndarray:
    """Thruster commands as they arrive over the link (float32), back in float64."""
    return np.array(to_float32(commands))
