"""dA/dxi at a nominal point: the blocks A21 = dA2/d eta and A22 = dA2/d eta_dot.

The controller's model (see `model`) is xi_dot = [eta_dot; A2(xi)] + B tau_breve, so its
Jacobian is A = [[A11, A12], [A21, A22]] with A11 = 0 and A12 = I (the paper's regular form).

Two independent methods (a test compares them):

- `linearize_analytic`: closed-form chain rule. With v = R^T p_dot, omega = E(Theta) Theta_dot
  (E = T^-1, Fossen Eq. 2.29) and a = -M0^-1 n0(eta, nu) the unforced body acceleration,
      A2_translation = R (a_v + omega x v)                      (d/dt of p_dot = R v)
      A2_rotation    = T (a_omega - E_dot Theta_dot)            (d/dt of omega = E Theta_dot)
  differentiated with dR/dphi = R S(e1), dR/dtheta = R S(Rx(phi)^T e2), dR/dpsi = S(e3) R,
  the partials of E (first and second order, simple trigonometric entries), the restoring
  forces' partials, and d(C(nu) nu)/d nu = C(nu) + [C(e_j) nu]_j (C is linear in nu,
  Fossen Eq. 3.46), d(D(nu) nu)/d nu = -diag(linear + 2 quadratic |nu|).
- `linearize_numeric`: central differences of `model.unforced_acceleration` (which is built
  on the vehicle package's J, J_dot and hydro_forces, none of the code above).
"""

from __future__ import annotations

import math

import numpy as np

from ..vehicle import dynamics
from ..vehicle.dynamics import coriolis_from_mass
from ..vehicle.kinematics import euler_rate_matrix, rotation_body_to_ned, skew
from .model import NominalModel, unforced_acceleration

_E1 = np.array([1.0, 0.0, 0.0])
_E3 = np.array([0.0, 0.0, 1.0])


def _rate_inverse_partials(phi: float, theta: float):
    """E = T^-1 and dE/dphi, dE/dtheta, and the second partials (E does not depend on psi)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    E = np.array([[1.0, 0.0, -st], [0.0, cf, ct * sf], [0.0, -sf, ct * cf]])
    E_f = np.array([[0.0, 0.0, 0.0], [0.0, -sf, ct * cf], [0.0, -cf, -ct * sf]])
    E_t = np.array([[0.0, 0.0, -ct], [0.0, 0.0, -st * sf], [0.0, 0.0, -st * cf]])
    E_ff = np.array([[0.0, 0.0, 0.0], [0.0, -cf, -ct * sf], [0.0, sf, -ct * cf]])
    E_ft = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -st * cf], [0.0, 0.0, st * sf]])
    E_tt = np.array([[0.0, 0.0, st], [0.0, 0.0, -ct * sf], [0.0, 0.0, -ct * cf]])
    return E, (E_f, E_t), ((E_ff, E_ft), (E_ft, E_tt))


def _restoring_partials(model: NominalModel, phi: float, theta: float) -> np.ndarray:
    """dg/d[phi, theta, psi] (6 x 3) of Fossen Eq. 4.6."""
    p = model.params
    W, B = p.weight_n, p.buoyancy_n
    D = W - B
    X = p.r_g_m[0] * W - p.r_b_m[0] * B
    Y = p.r_g_m[1] * W - p.r_b_m[1] * B
    Z = p.r_g_m[2] * W - p.r_b_m[2] * B
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    G = np.zeros((6, 3))
    G[:, 0] = [0.0, -D * ct * cf, D * ct * sf, Y * ct * sf + Z * ct * cf, -X * ct * sf, -X * ct * cf]
    G[:, 1] = [D * ct, D * st * sf, D * st * cf, Y * st * cf - Z * st * sf, Z * ct - X * st * cf,
               X * st * sf - Y * ct]
    return G


def _quadratic_form_jacobian(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """d(C(nu) nu)/d nu for the Coriolis matrix of M (C is linear in nu)."""
    J = coriolis_from_mass(M, nu).copy()
    for j in range(6):
        e = np.zeros(6)
        e[j] = 1.0
        J[:, j] += coriolis_from_mass(M, e) @ nu
    return J


def hydro_velocity_jacobian(model: NominalModel, nu: np.ndarray) -> np.ndarray:
    """d n0 / d nu (restoring forces do not depend on nu)."""
    p = model.params
    return (
        _quadratic_form_jacobian(model.rigid_body_mass, nu)
        + _quadratic_form_jacobian(model.added_mass, nu)
        + np.diag(-p.linear_damping - 2.0 * p.quadratic_damping * np.abs(nu))
    )


def linearize_analytic(model: NominalModel, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A21, A22) at xi by the closed-form chain rule (see the module docstring)."""
    eta, eta_dot = xi[:6], xi[6:]
    phi, theta, psi = eta[3], eta[4], eta[5]
    p_dot, Th_dot = eta_dot[:3], eta_dot[3:]
    R = rotation_body_to_ned(phi, theta, psi)
    T = euler_rate_matrix(phi, theta)  # raises SingularityError near theta = +-90 deg
    E, (E_f, E_t), E2 = _rate_inverse_partials(phi, theta)
    cf, sf = math.cos(phi), math.sin(phi)
    dR = (R @ skew(_E1), R @ skew(np.array([0.0, cf, -sf])), skew(_E3) @ R)
    dE = (E_f, E_t, np.zeros((3, 3)))

    v = R.T @ p_dot
    omega = E @ Th_dot
    nu = np.concatenate([v, omega])
    a = -model.mass_inv @ dynamics.hydro_forces(model.params, eta, nu)
    G = -model.mass_inv @ hydro_velocity_jacobian(model, nu)
    a_eta = -model.mass_inv @ _restoring_partials(model, phi, theta)

    # h = E_dot Theta_dot = phi_dot E_f Theta_dot + theta_dot E_t Theta_dot
    h = Th_dot[0] * (E_f @ Th_dot) + Th_dot[1] * (E_t @ Th_dot)
    dh_dTh_dot = (
        np.outer(E_f @ Th_dot, _E1) + Th_dot[0] * E_f
        + np.outer(E_t @ Th_dot, np.array([0.0, 1.0, 0.0])) + Th_dot[1] * E_t
    )

    A22 = np.zeros((6, 6))
    A22[:3, :3] = R @ (G[:3, :3] + skew(omega)) @ R.T
    A22[:3, 3:] = R @ (G[:3, 3:] - skew(v)) @ E
    A22[3:, :3] = T @ G[3:, :3] @ R.T
    A22[3:, 3:] = T @ (G[3:, 3:] @ E - dh_dTh_dot)

    A21 = np.zeros((6, 6))  # columns x, y, z stay zero: nothing depends on position
    trans = a[:3] + np.cross(omega, v)
    rot = a[3:] - h
    for k in range(3):
        dv = dR[k].T @ p_dot
        dw = dE[k] @ Th_dot
        da = a_eta[:, k] + G[:, :3] @ dv + G[:, 3:] @ dw
        if k < 2:
            dh = Th_dot[0] * (E2[0][k] @ Th_dot) + Th_dot[1] * (E2[1][k] @ Th_dot)
        else:
            dh = np.zeros(3)
        dT = -T @ dE[k] @ T
        A21[:3, 3 + k] = dR[k] @ trans + R @ (da[:3] + np.cross(omega, dv) + np.cross(dw, v))
        A21[3:, 3 + k] = dT @ rot + T @ (da[3:] - dh)
    return A21, A22


def linearize_numeric(
    model: NominalModel, xi: np.ndarray, step: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """(A21, A22) at xi by central differences of A2 (step relative to max(1, |xi_j|))."""
    xi = np.asarray(xi, dtype=float)
    D = np.zeros((6, 12))
    for j in range(12):
        h = step * max(1.0, abs(xi[j]))
        plus, minus = xi.copy(), xi.copy()
        plus[j] += h
        minus[j] -= h
        D[:, j] = (unforced_acceleration(model, plus) - unforced_acceleration(model, minus)) / (2 * h)
    return D[:, :6], D[:, 6:]
