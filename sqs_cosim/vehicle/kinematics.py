"""Kinematics in Fossen's notation (Fossen 2011, Ch. 2): 3-2-1 (zyx) Euler angles, NED/FRD.

eta = [x, y, z, phi, theta, psi], nu = [u, v, w, p, q, r]; eta_dot = J(eta) nu (Eq. 2.40).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import SingularityError

# The names of the 12 state components, eta then nu: the plant FMU's outputs and the
# controller's error messages use these.
STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")

# |theta| within this of 90 degrees is treated as the Euler singularity (cos(theta) < ~1.7e-3).
PITCH_SINGULARITY_MARGIN_RAD = math.radians(0.1)

# Standard gravity, the g an accelerometer model subtracts (`specific_force_body`): the value
# ArduPilot calls GRAVITY_MSS, so that our plant level at rest reads exactly what ArduSub
# expects of its IMU, [0, 0, -9.80665] (libraries/SITL/examples/JSON/pybullet/robot.py
# subtracts the same constant). The FMU's C gets it generated from here (plant/generate.py).
STANDARD_GRAVITY_M_S2 = 9.80665


def skew(a: np.ndarray) -> np.ndarray:
    """S(a) with S(a) b = a x b (Fossen Eq. 2.9)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def pitch_singularity_error(theta: float) -> SingularityError:
    return SingularityError(
        f"pitch theta = {math.degrees(theta):.3f} deg is within "
        f"{math.degrees(PITCH_SINGULARITY_MARGIN_RAD)} deg of +-90 deg, where 3-2-1 Euler "
        "angles are singular; keep |theta| below 90 deg"
    )


def check_pitch(theta: float) -> None:
    if abs(math.cos(theta)) < math.sin(PITCH_SINGULARITY_MARGIN_RAD):
        raise pitch_singularity_error(theta)


def rotation_body_to_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_b^n(Theta) (Fossen Eq. 2.18)."""
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth],
            [spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi],
            [-sth, cth * sphi, cth * cphi],
        ]
    )


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """T_Theta(Theta), Theta_dot = T omega (Fossen Eq. 2.28); singular at theta = +-90 deg."""
    check_pitch(theta)
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, tth = math.cos(theta), math.tan(theta)
    return np.array(
        [
            [1.0, sphi * tth, cphi * tth],
            [0.0, cphi, -sphi],
            [0.0, sphi / cth, cphi / cth],
        ]
    )


def euler_rate_matrix_inverse(phi: float, theta: float) -> np.ndarray:
    """T_Theta^-1 (Fossen Eq. 2.29): omega = T^-1 Theta_dot; defined everywhere."""
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    return np.array([[1.0, 0.0, -sth], [0.0, cphi, cth * sphi], [0.0, -sphi, cth * cphi]])


def jacobian(eta: np.ndarray) -> np.ndarray:
    """J(eta) = diag(R(Theta), T(Theta)) (Fossen Eq. 2.40)."""
    J = np.zeros((6, 6))
    J[:3, :3] = rotation_body_to_ned(eta[3], eta[4], eta[5])
    J[3:, 3:] = euler_rate_matrix(eta[3], eta[4])
    return J


def jacobian_inverse(eta: np.ndarray) -> np.ndarray:
    """J(eta)^-1 = diag(R^T, T^-1), in closed form (no numerical inversion)."""
    check_pitch(eta[4])
    Jinv = np.zeros((6, 6))
    Jinv[:3, :3] = rotation_body_to_ned(eta[3], eta[4], eta[5]).T
    Jinv[3:, 3:] = euler_rate_matrix_inverse(eta[3], eta[4])
    return Jinv


def jacobian_derivative(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """dJ/dt along eta_dot = J(eta) nu: diag(R S(omega), dT/dt)."""
    phi, theta = eta[3], eta[4]
    R = rotation_body_to_ned(phi, theta, eta[5])
    omega = nu[3:]
    phi_dot, theta_dot, _ = euler_rate_matrix(phi, theta) @ omega
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    sec2 = 1.0 / cth**2
    # Derivatives of the entries of T (Eq. 2.28) by the chain rule in phi and theta.
    dT = np.array(
        [
            [0.0, cphi * phi_dot * sth / cth + sphi * sec2 * theta_dot,
             -sphi * phi_dot * sth / cth + cphi * sec2 * theta_dot],
            [0.0, -sphi * phi_dot, -cphi * phi_dot],
            [0.0, cphi * phi_dot / cth + sphi * sth * sec2 * theta_dot,
             -sphi * phi_dot / cth + cphi * sth * sec2 * theta_dot],
        ]
    )
    Jdot = np.zeros((6, 6))
    Jdot[:3, :3] = R @ skew(omega)
    Jdot[3:, 3:] = dT
    return Jdot


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Smallest signed angle, in [-pi, pi) (Fossen's ssa). A Python float stays one: the same
    floor-modulo as numpy's, bit for bit, at a fraction of the cost (the recorder wraps three
    angles per step)."""
    if type(angle) is float:
        return (angle + math.pi) % (2.0 * math.pi) - math.pi
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def unwrap_to(angle: float, previous: float) -> float:
    """`angle` plus the multiple of 2 pi that brings it nearest `previous` (continuous yaw);
    `angle` itself, bit for bit, when no turn is added."""
    turns = round((previous - angle) / (2.0 * math.pi))
    return angle + 2.0 * math.pi * turns if turns else angle


def euler_to_quaternion(phi: float, theta: float, psi: float) -> np.ndarray:
    """Unit quaternion [w, x, y, z] of R_b^n(Theta) (Fossen Eq. 2.41 ff.), w >= 0."""
    c1, s1 = math.cos(psi / 2), math.sin(psi / 2)
    c2, s2 = math.cos(theta / 2), math.sin(theta / 2)
    c3, s3 = math.cos(phi / 2), math.sin(phi / 2)
    q = np.array(
        [
            c1 * c2 * c3 + s1 * s2 * s3,
            c1 * c2 * s3 - s1 * s2 * c3,
            c1 * s2 * c3 + s1 * c2 * s3,
            s1 * c2 * c3 - c1 * s2 * s3,
        ]
    )
    return q if q[0] >= 0.0 else -q


def quaternion_to_euler(q) -> np.ndarray:
    """[phi, theta, psi] of a quaternion [w, x, y, z] (normalized first); psi in (-pi, pi]."""
    w, x, y, z = (float(c) for c in q)
    return np.array(euler_angles(w, x, y, z))


def euler_angles(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """`quaternion_to_euler` in plain floats (for per-step code that needs no array)."""
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    phi = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - x * z))))
    psi = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return phi, theta, psi


def body_acceleration(nu: np.ndarray, nu_dot: np.ndarray) -> np.ndarray:
    """The body origin's acceleration relative to NED, in body FRD axes (m/s^2): the body-frame
    derivative of v plus the transport term, v_dot + omega x v (Fossen Eq. 2.39's d/dt R v)."""
    nu, nu_dot = np.asarray(nu, dtype=float), np.asarray(nu_dot, dtype=float)
    return nu_dot[:3] + np.cross(nu[3:6], nu[:3])


def gravity_body(phi: float, theta: float) -> np.ndarray:
    """Standard gravity, g e_z of NED, in body FRD axes: g R^T e_z = g [-s theta, c theta s phi, c theta c phi]."""
    cth = math.cos(theta)
    return STANDARD_GRAVITY_M_S2 * np.array([-math.sin(theta), cth * math.sin(phi), cth * math.cos(phi)])


def specific_force_body(eta: np.ndarray, acceleration_body_m_s2: np.ndarray) -> np.ndarray:
    """What an accelerometer at the body origin reads, body FRD (m/s^2): the acceleration minus
    gravity. Level at rest it is [0, 0, -g]: the reaction that holds the vehicle up."""
    return np.asarray(acceleration_body_m_s2, dtype=float) - gravity_body(eta[3], eta[4])
