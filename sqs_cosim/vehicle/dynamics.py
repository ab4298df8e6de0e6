"""Rigid-body and hydrodynamic terms of the 6-DOF model (Fossen 2011, Ch. 3, 4, 6, 7):

    M nu_dot + C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau - M_A nu_c_dot

with M = M_RB + M_A, nu_r = nu - nu_c the velocity relative to an irrotational ocean current
that is constant in NED (so nu_c_dot = [-omega x v_c, 0] in the body frame, Fossen Eq. 10.5).
Every function is pure: arrays in, new arrays out.
"""

from __future__ import annotations

import math

import numpy as np

from .kinematics import jacobian, rotation_body_to_ned, skew
from .params import VehicleParams


def rigid_body_mass(params: VehicleParams) -> np.ndarray:
    """M_RB about the CO (Fossen Eq. 3.44), inertia given about the CO."""
    m = params.mass_kg
    S = skew(params.r_g_m)
    M = np.zeros((6, 6))
    M[:3, :3] = m * np.eye(3)
    M[:3, 3:] = -m * S
    M[3:, :3] = m * S
    M[3:, 3:] = np.diag(params.inertia_kg_m2)
    return M


def added_mass(params: VehicleParams) -> np.ndarray:
    """M_A = -diag(X_udot, ..., N_rdot) (Fossen Eq. 6.88, diagonal case)."""
    return np.diag(-params.added_mass)


def mass_matrix(params: VehicleParams) -> np.ndarray:
    """M = M_RB + M_A."""
    return rigid_body_mass(params) + added_mass(params)


def coriolis_from_mass(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """The skew-symmetric C(nu) of a symmetric 6x6 mass matrix (Fossen Thm 3.2, Eq. 3.46)."""
    v1, v2 = nu[:3], nu[3:]
    a = M[:3, :3] @ v1 + M[:3, 3:] @ v2
    b = M[3:, :3] @ v1 + M[3:, 3:] @ v2
    C = np.zeros((6, 6))
    C[:3, 3:] = -skew(a)
    C[3:, :3] = -skew(a)
    C[3:, 3:] = -skew(b)
    return C


def damping(params: VehicleParams, nu_r: np.ndarray) -> np.ndarray:
    """D(nu_r) = -diag(linear) - diag(quadratic)|nu_r| (Fossen Eq. 6.95 ff., diagonal)."""
    return np.diag(-params.linear_damping - params.quadratic_damping * np.abs(nu_r))


def restoring(params: VehicleParams, eta: np.ndarray) -> np.ndarray:
    """g(eta) for weight W at r_g and buoyancy B at r_b (Fossen Eq. 4.6)."""
    W, B = params.weight_n, params.buoyancy_n
    xg, yg, zg = params.r_g_m
    xb, yb, zb = params.r_b_m
    cphi, sphi = math.cos(eta[3]), math.sin(eta[3])
    cth, sth = math.cos(eta[4]), math.sin(eta[4])
    return np.array(
        [
            (W - B) * sth,
            -(W - B) * cth * sphi,
            -(W - B) * cth * cphi,
            -(yg * W - yb * B) * cth * cphi + (zg * W - zb * B) * cth * sphi,
            (zg * W - zb * B) * sth + (xg * W - xb * B) * cth * cphi,
            -(xg * W - xb * B) * cth * sphi - (yg * W - yb * B) * sth,
        ]
    )


def current_in_body(eta: np.ndarray, current_ned_m_s: np.ndarray) -> np.ndarray:
    """nu_c = [R^T v_c, 0, 0, 0]: the ocean current's velocity in the body frame."""
    nu_c = np.zeros(6)
    nu_c[:3] = rotation_body_to_ned(eta[3], eta[4], eta[5]).T @ current_ned_m_s
    return nu_c


def hydro_forces(
    params: VehicleParams, eta: np.ndarray, nu: np.ndarray, current_ned_m_s: np.ndarray | None = None
) -> np.ndarray:
    """Every force except tau, as n(eta, nu) in M nu_dot = tau - n(eta, nu)."""
    M_RB = rigid_body_mass(params)
    M_A = added_mass(params)
    if current_ned_m_s is None:
        nu_r = nu
        current_term = np.zeros(6)
    else:
        nu_c = current_in_body(eta, np.asarray(current_ned_m_s, dtype=float))
        nu_r = nu - nu_c
        nu_c_dot = np.zeros(6)
        nu_c_dot[:3] = -np.cross(nu[3:], nu_c[:3])
        current_term = M_A @ nu_c_dot
    return (
        coriolis_from_mass(M_RB, nu) @ nu
        + coriolis_from_mass(M_A, nu_r) @ nu_r
        + damping(params, nu_r) @ nu_r
        + restoring(params, eta)
        + current_term
    )


def body_acceleration(
    params: VehicleParams,
    eta: np.ndarray,
    nu: np.ndarray,
    tau: np.ndarray,
    current_ned_m_s: np.ndarray | None = None,
) -> np.ndarray:
    """nu_dot = M^-1 (tau - n(eta, nu))."""
    return np.linalg.solve(mass_matrix(params), tau - hydro_forces(params, eta, nu, current_ned_m_s))


def state_derivative(
    params: VehicleParams,
    state: np.ndarray,
    tau: np.ndarray,
    current_ned_m_s: np.ndarray | None = None,
) -> np.ndarray:
    """d/dt [eta; nu] = [J(eta) nu; nu_dot] for a 12-vector state."""
    eta, nu = state[:6], state[6:]
    return np.concatenate(
        [jacobian(eta) @ nu, body_acceleration(params, eta, nu, tau, current_ned_m_s)]
    )


def kinetic_energy(params: VehicleParams, nu: np.ndarray) -> float:
    """T = 1/2 nu^T M nu (rigid body plus added mass)."""
    return 0.5 * float(nu @ mass_matrix(params) @ nu)


def potential_energy(params: VehicleParams, eta: np.ndarray) -> float:
    """U(eta) whose gradient gives g(eta) = J(eta)^T dU/d(eta) (z down, so weight lowers U).

    Weight W at p + R r_g and buoyancy B at p + R r_b:
    U = (B - W) z + e_z^T R(Theta) (B r_b - W r_g), e_z^T R = [-s(theta), c(theta)s(phi), c(theta)c(phi)].
    """
    cphi, sphi = math.cos(eta[3]), math.sin(eta[3])
    cth, sth = math.cos(eta[4]), math.sin(eta[4])
    third_row = np.array([-sth, cth * sphi, cth * cphi])
    moment = params.buoyancy_n * params.r_b_m - params.weight_n * params.r_g_m
    return float((params.buoyancy_n - params.weight_n) * eta[2] + third_row @ moment)
