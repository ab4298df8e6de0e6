"""The controller FMU's resource: the offline design, the law's constants and the reference
trajectory's, in one versioned, checksummed binary file that c_sources/ctrl_model.c reads at
instantiation (a damaged or foreign file is an FMI Error there, never a wrong command).

Layout (little-endian): a 32-byte header, then named sections.

    header:  magic "SQSDSGN1" (8) | version u32 | sections u32 | payload bytes u64 | FNV-1a-64 of the payload u64
    section: name (32, NUL-padded) | count u64 | count float64

The law's sections are `FastLaw.sections()` (every field of SqsLaw, by the names of the C
library's layout table, which fast.py's mirror is held to); the trajectory's are the constants
trajectory.py derives once, evaluated by c_sources/sqs_trajectory.c.
"""

from __future__ import annotations

import struct

import numpy as np

from ..controller.adaptive_controller import SqsAdaptiveController
from ..trajectory import Helix, Lawnmower, Trajectory, turn_quadrature

MAGIC = b"SQSDSGN1"
VERSION = 1
FILE_NAME = "design.sqsd"
NAME_SIZE = 32
_HEADER = struct.Struct("<8sIIQQ")
# The fixed part of the trajectory section, in sqs_trajectory.h's order (SQS_TR_*).
TRAJECTORY_HEAD = ("kind", "identity", "cos", "sin", "delta", "shift_x", "shift_y", "shift_z", "radius", "omega",
                   "climb", "psi0", "speed", "leg_length", "leg_duration", "turn_duration", "period", "n_legs")
KINDS = {Helix: 1, Lawnmower: 2}


def fnv1a(data: bytes) -> int:
    """FNV-1a, 64 bits (ctrl_model.c's)."""
    value = 14695981039346656037
    for byte in data:
        value = ((value ^ byte) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return value


def trajectory_sections(trajectory: Trajectory) -> dict[str, np.ndarray]:
    """What sqs_trajectory.c evaluates a helix or lawnmower from: its parameters and the
    constants trajectory.py derived from them (placement, legs, turn time, quadrature)."""
    head = dict.fromkeys(TRAJECTORY_HEAD, 0.0)
    identity, cos, sin, delta, shift = trajectory.placement()
    head.update(kind=KINDS[type(trajectory)], identity=float(identity), cos=cos, sin=sin, delta=delta, n_legs=1.0,
                shift_x=shift[0], shift_y=shift[1], shift_z=shift[2])
    legs = np.zeros((1, 4))
    if isinstance(trajectory, Helix):
        head.update(radius=trajectory.radius_m, omega=trajectory.omega_rad_s, climb=trajectory.climb_m_s,
                    psi0=trajectory.psi0_rad)
    else:
        head.update(speed=trajectory.speed_m_s, leg_length=trajectory.leg_length_m,
                    leg_duration=trajectory.leg_duration_s, turn_duration=trajectory.turn_duration_s,
                    period=trajectory.period_s, n_legs=float(trajectory.n_legs))
        legs = np.array(trajectory.legs())
    return {"trajectory": np.array([float(head[k]) for k in TRAJECTORY_HEAD]),
            "trajectory.gl": np.concatenate(turn_quadrature()).astype(float),
            "trajectory.legs": legs.ravel()}


def design_sections(controller: SqsAdaptiveController) -> dict[str, np.ndarray]:
    return controller.law_sections() | trajectory_sections(controller.trajectory)


def design_bytes(sections: dict[str, np.ndarray]) -> bytes:
    payload = bytearray()
    for name, values in sections.items():
        encoded = name.encode()
        assert len(encoded) < NAME_SIZE, name
        values = np.ascontiguousarray(values, dtype="<f8").ravel()
        payload += encoded.ljust(NAME_SIZE, b"\0") + struct.pack("<Q", values.size) + values.tobytes()
    payload = bytes(payload)
    return _HEADER.pack(MAGIC, VERSION, len(sections), len(payload), fnv1a(payload)) + payload


def checksum_of(data: bytes) -> int:
    """The checksum field of a design file (the one the binary is pinned to)."""
    return _HEADER.unpack_from(data)[4]
