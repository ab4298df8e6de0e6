"""Frame and attitude conventions, converted to the master's: world NED, body FRD, 3-2-1
Euler angles (Fossen), quaternions [w, x, y, z] body-to-world with w >= 0.

Pure functions on small arrays. ENU and FLU are the common alternatives (ROS REP 103):
  world: (north, east, down) = (y_enu, x_enu, -z_enu)     a rotation by pi about (1, 1, 0)/sqrt 2
  body:  (fwd, right, down)  = (x_flu, -y_flu, -z_flu)    a rotation by pi about x
Both maps are their own inverse, so each function here converts either way.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ..vehicle.kinematics import euler_rate_matrix_inverse, rotation_body_to_ned

WORLD_FRAMES = ("NED", "ENU")
BODY_FRAMES = ("FRD", "FLU")

# The axis permutations as matrices (each symmetric and its own inverse).
NED_FROM_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FRD_FROM_FLU = np.diag([1.0, -1.0, -1.0])
# The same maps as unit quaternions [w, x, y, z].
_HALF_SQRT2 = math.sqrt(0.5)
Q_NED_FROM_ENU = np.array([0.0, _HALF_SQRT2, _HALF_SQRT2, 0.0])
Q_FRD_FROM_FLU = np.array([0.0, 1.0, 0.0, 0.0])


def world_vector_to_ned(vector: np.ndarray, world: str) -> np.ndarray:
    """A position or world-frame velocity given in `world` (NED or ENU), in NED; also NED -> world."""
    v = np.asarray(vector, dtype=float)
    return np.array([v[1], v[0], -v[2]]) if world == "ENU" else v.copy()


def body_vector_to_frd(vector: np.ndarray, body: str) -> np.ndarray:
    """A body-frame vector given in `body` (FRD or FLU), in FRD; also FRD -> body."""
    v = np.asarray(vector, dtype=float)
    return np.array([v[0], -v[1], -v[2]]) if body == "FLU" else v.copy()


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions [w, x, y, z] (rotation b first, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def positive_w(q: np.ndarray) -> np.ndarray:
    """The same rotation with w >= 0 (q and -q are one rotation); not renormalized, so an
    identity conversion keeps the FMU's bits."""
    q = np.array(q, dtype=float)
    return -q if q[0] < 0.0 else q


def quaternion_to_ned_frd(q: np.ndarray, world: str, body: str) -> np.ndarray:
    """Body-to-world quaternion [w, x, y, z] of a `body` frame in a `world` frame, as FRD in NED
    (and back: the maps are involutions). q_ned_frd = q_ned_enu * q * q_flu_frd."""
    q = np.asarray(q, dtype=float)
    if world == "ENU":
        q = quaternion_multiply(Q_NED_FROM_ENU, q)
    if body == "FLU":
        q = quaternion_multiply(q, Q_FRD_FROM_FLU)
    return positive_w(q)


def euler_to_ned_frd(angles: np.ndarray, world: str, body: str) -> np.ndarray:
    """3-2-1 Euler angles [roll, pitch, yaw] of a `body` frame in a `world` frame, as FRD in
    NED (and back: the map is its own inverse).

    ENU/FLU has the closed form (roll, -pitch, pi/2 - yaw), which keeps yaw continuous; the
    mixed pairs (NED/FLU, ENU/FRD) go through the rotation matrix P_world R P_body."""
    phi, theta, psi = (float(a) for a in angles)
    if world == "NED" and body == "FRD":
        return np.array([phi, theta, psi])
    if world == "ENU" and body == "FLU":
        return np.array([phi, -theta, math.pi / 2 - psi])
    # Mixed conventions: R_ned_frd = P_world R P_body, then back to angles.
    R = rotation_body_to_ned(phi, theta, psi)
    if world == "ENU":
        R = NED_FROM_ENU @ R
    if body == "FLU":
        R = R @ FRD_FROM_FLU
    return rotation_to_euler(R)


def heading_to_ned(yaw: float, world: str) -> float:
    """The heading (yaw of the body's forward axis, about the world's vertical) given in `world`,
    as the NED yaw psi; also NED -> world. In ENU yaw counts counterclockwise from east, so
    psi = pi/2 - yaw. Forward is the same axis in FRD and FLU, so the body frame plays no part."""
    return math.pi / 2 - float(yaw) if world == "ENU" else float(yaw)


def euler_rates_to_ned_frd(rates: np.ndarray, world: str, body: str) -> np.ndarray:
    """Time derivatives of the Euler angles, converted like `euler_to_ned_frd` (ENU/FLU and
    NED/FRD only: the mixed cases have no angle-independent map)."""
    r = np.asarray(rates, dtype=float)
    if world == "NED" and body == "FRD":
        return r.copy()
    if world == "ENU" and body == "FLU":
        return np.array([r[0], -r[1], -r[2]])
    raise ConfigError("Euler-rate outputs are supported for NED/FRD and ENU/FLU conventions only")


def rotation_to_euler(R: np.ndarray) -> np.ndarray:
    """3-2-1 Euler angles of a rotation matrix R_b^n (Fossen Eq. 2.18 inverted)."""
    phi = math.atan2(R[2, 1], R[2, 2])
    theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    psi = math.atan2(R[1, 0], R[0, 0])
    return np.array([phi, theta, psi])


def world_velocity_to_body(eta: np.ndarray, velocity_ned: np.ndarray) -> np.ndarray:
    """Body FRD components of a NED vector at attitude eta: R(Theta)^T v."""
    return rotation_body_to_ned(eta[3], eta[4], eta[5]).T @ np.asarray(velocity_ned, dtype=float)


def body_velocity_to_world(eta: np.ndarray, velocity_body: np.ndarray) -> np.ndarray:
    """NED components of a body FRD vector at attitude eta: R(Theta) v."""
    return rotation_body_to_ned(eta[3], eta[4], eta[5]) @ np.asarray(velocity_body, dtype=float)


def euler_rates_to_body_rates(eta: np.ndarray, euler_rates: np.ndarray) -> np.ndarray:
    """omega = T(Theta)^-1 Theta_dot (Fossen Eq. 2.29), NED/FRD."""
    return euler_rate_matrix_inverse(eta[3], eta[4]) @ np.asarray(euler_rates, dtype=float)


def body_rates_to_euler_rates(eta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Theta_dot = T(Theta) omega, NED/FRD."""
    return np.linalg.solve(euler_rate_matrix_inverse(eta[3], eta[4]), np.asarray(omega, dtype=float))


