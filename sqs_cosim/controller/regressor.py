"""The regressor Phi: the unknown part of the hydrodynamic forces, linear in Theta.

Theta (18) = true - nominal of the diagonal hydrodynamic derivatives, in Fossen's signs and
the vehicle file's order:

    Theta = [d X_udot .. d N_rdot (6), d X_u .. d N_r (6), d X_u|u| .. d N_r|r| (6)].

With M_A = -diag(added mass) (Fossen Eq. 6.88), C_A(nu) its skew-symmetric Coriolis matrix
(Fossen Eq. 3.46, linear in M_A) and D(nu) = -diag(linear) - diag(quadratic)|nu|,

    (M - M0) nu_dot + (C_A - C_A0)(nu) nu + (D - D0)(nu) nu = Phi(nu, nu_dot) Theta,

so that the true vehicle M nu_dot + n(eta, nu) = tau reads M0 nu_dot + n0 + Phi Theta = tau.
The rigid-body terms are assumed known, so Phi does not depend on eta (no current); the
weight and the geometry of the restoring terms too, the buoyancy below.
For diagonal M_A = diag(m), C_A(nu) nu = [omega x (m_v . v); v x (m_v . v) + omega x (m_w . omega)]:
column k of d(C_A nu)/dm is v_k [S(omega) e_k; S(v) e_k] (k < 3) or omega_j [0; S(omega) e_j].

Restoring (our addition, not in the paper; `[controller] restoring_adaptation`, on by default).
The paper takes g(eta) as known. The buoyancy B is a vehicle parameter as uncertain as the
hydrodynamic derivatives (a payload, a foam block, fresh against salt water change it by
per cents), and g(eta) is linear in it. With the weight W at r_g and the buoyancy at r_b
(Fossen Eq. 4.6; the forces are constant in NED, f_W = W e_z, f_B = -B e_z with z down),

    g(eta) = -[R^T (f_W + f_B); r_g x R^T f_W + r_b x R^T f_B],   R^T e_z = [-s_th, c_th s_phi, c_th c_phi],

so with delta_B = B - B0 (N), the true minus the nominal buoyancy,

    g(eta) = g0(eta) + phi_B(eta) delta_B,   phi_B = dg/dB = [k; r_b x k],  k = R^T e_z,

componentwise phi_B = [-s_th, c_th s_phi, c_th c_phi, y_b c_th c_phi - z_b c_th s_phi,
-z_b s_th - x_b c_th c_phi, x_b c_th s_phi + y_b s_th]. The centre of buoyancy r_b is the
nominal vehicle's (the geometry is known; only the size of B is not). The true vehicle then
reads M0 nu_dot + n0 + Phi Theta + phi_B delta_B = tau: one more column of the regressor,
and the law estimates delta_B with Y_B = J M0^-1 phi_B as it estimates Theta (see `law`).
It depends on the attitude alone and never vanishes (|k| = 1), so unlike most directions of
Theta it is excited on any trajectory; on the helix's steady climb it is nearly collinear
with the heave damping (both a constant heave force), so the two share what they hold.

Disturbance (our addition, not in the paper; `[controller] disturbance_adaptation`). A
constant force f in NED (N) and a constant moment m in the body frame (N m) act on the
vehicle: M nu_dot + n = tau + [R^T f; m], R = R(phi, theta, psi) of Fossen Eq. 2.18. Moved
to the left, they are one more term linear in unknown constants,

    M0 nu_dot + n0 + Phi Theta + Phi_d(eta) d = tau,  Phi_d = -[[R^T, 0], [0, I3]],  d = [f; m],

so the same law estimates d with Y_d = J M0^-1 Phi_d (see `law`). An ocean current and a
buoyancy error make such a force: buoyancy exactly (its force is constant in NED), a current
to first order (its damping force along the helix varies with the heading around a mean;
the estimate follows the slow part).
"""

from __future__ import annotations

import math

import numpy as np

from ..vehicle.kinematics import rotation_body_to_ned

N_THETA = 18
N_RESTORING = 1
N_DISTURBANCE = 6
_DIAG = np.arange(6)


def regressor(nu: np.ndarray, nu_dot: np.ndarray) -> np.ndarray:
    """Phi (6 x 18) at body velocity nu and body acceleration nu_dot (the regressor's input)."""
    nu = np.asarray(nu, dtype=float)
    u, v, w, p, q, r = nu.tolist()
    Phi = np.zeros((6, N_THETA))
    # S(omega) diag(v_lin), S(v_lin) diag(v_lin), S(omega) diag(omega): dC_A nu / dm.
    S_w = np.array([[0.0, -r, q], [r, 0.0, -p], [-q, p, 0.0]])
    S_v = np.array([[0.0, -w, v], [w, 0.0, -u], [-v, u, 0.0]])
    lin, ang = nu[:3], nu[3:]
    Phi[:3, :3] = -S_w * lin
    Phi[3:, :3] = -S_v * lin
    Phi[3:, 3:6] = -S_w * ang
    # Added-mass inertia: -diag(nu_dot) (M_A = -diag(added mass)).
    Phi[_DIAG, _DIAG] -= nu_dot
    # Damping: D nu = -diag(lin) nu - diag(quad) |nu| nu.
    Phi[_DIAG, _DIAG + 6] = -nu
    Phi[_DIAG, _DIAG + 12] = -np.abs(nu) * nu
    return Phi


def restoring_regressor(eta: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """phi_B(eta) (6) = dg/dB of Fossen Eq. 4.6: [k; r_b x k], k = R(eta)^T e_z (the unit
    downward NED axis in body axes; the buoyancy force -B e_z acts at r_b)."""
    cphi, sphi = math.cos(eta[3]), math.sin(eta[3])
    cth, sth = math.cos(eta[4]), math.sin(eta[4])
    k = np.array([-sth, cth * sphi, cth * cphi])
    return np.concatenate([k, np.cross(np.asarray(r_b, dtype=float), k)])


def restoring_error(true_params, nominal_params) -> float:
    """delta_B = B - B0 (N), the restoring parameter the adaptation estimates."""
    return float(true_params.buoyancy_n - nominal_params.buoyancy_n)


def restoring_box(nominal_params, bound_factor: float) -> tuple[float, float]:
    """(lower, upper) of delta_B by `theta_box`'s prior applied to B: 0 <= B <= c B0."""
    c = float(bound_factor)
    if not c >= 1.0 or math.isinf(c):
        raise ValueError(f"restoring box: bound factor must be finite and >= 1, got {bound_factor!r}")
    b0 = float(nominal_params.buoyancy_n)
    return -b0, (c - 1.0) * b0


def disturbance_regressor(eta: np.ndarray) -> np.ndarray:
    """Phi_d(eta) (6 x 6) = -blockdiag(R^T, I3): a NED force and a body moment on the left."""
    Phi_d = np.zeros((6, N_DISTURBANCE))
    Phi_d[:3, :3] = -rotation_body_to_ned(eta[3], eta[4], eta[5]).T
    Phi_d[3:, 3:] = -np.eye(3)
    return Phi_d


def theta_error(true_params, nominal_params) -> np.ndarray:
    """Theta = true - nominal (18), the vector the adaptation estimates."""
    return np.concatenate(
        [
            true_params.added_mass - nominal_params.added_mass,
            true_params.linear_damping - nominal_params.linear_damping,
            true_params.quadratic_damping - nominal_params.quadratic_damping,
        ]
    )


def nominal_derivatives(nominal_params) -> np.ndarray:
    """The nominal model's 18 diagonal hydrodynamic derivatives, in Theta's order."""
    return np.concatenate(
        [nominal_params.added_mass, nominal_params.linear_damping, nominal_params.quadratic_damping]
    )


def theta_scale(nominal_params) -> np.ndarray:
    """The size of each component of Theta known a priori: |p0_k|, the nominal derivative's
    magnitude (a zero one takes the mean magnitude of its group of six: added mass, linear
    or quadratic damping). Weights the e-modification and the excitation figure."""
    p0 = np.abs(nominal_derivatives(nominal_params))
    scale = p0.copy()
    for group in range(3):
        block = p0[6 * group: 6 * group + 6]
        fallback = block[block > 0].mean() if np.any(block > 0) else 1.0
        scale[6 * group: 6 * group + 6] = np.where(block > 0, block, fallback)
    return scale


def disturbance_box(nominal_params, installed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of d = [f; m]: what the installed thrusters can push against, each
    force component at most the sum of their full thrusts, each moment component at most
    sum_j |T_kj| F_max (T the configuration matrix). A larger disturbance cannot be held
    anyway, so an estimate beyond it can only be wind-up."""
    T = np.asarray(nominal_params.configuration)[:, np.asarray(installed, dtype=bool)]
    f_max = nominal_params.max_thrust_n
    upper = np.empty(N_DISTURBANCE)
    upper[:3] = T.shape[1] * f_max
    upper[3:] = np.abs(T[3:]).sum(axis=1) * f_max
    return -upper, upper


def theta_box(nominal_params, bound_factor: float) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper): the box of physically possible Theta, from prior knowledge.

    Prior: every true derivative p_k has the sign of the nominal one p0_k (added mass and
    damping derivatives are all negative in Fossen's signs) and |p_k| <= c |p0_k| with
    c = bound_factor >= 1. So p_k lies between 0 and c p0_k, and Theta_k = p_k - p0_k between
    -p0_k and (c - 1) p0_k. Theta = 0 (the nominal model) is inside; a nominal derivative of
    zero pins its Theta_k to 0 (nothing to adapt). The true Theta is inside only if the
    nominal model is within a factor c of the truth: with the nominal factor 0.5, c >= 2.
    """
    c = float(bound_factor)
    if not c >= 1.0 or math.isinf(c):
        raise ValueError(f"theta box: bound factor must be finite and >= 1, got {bound_factor!r}")
    p0 = nominal_derivatives(nominal_params)
    a, b = -p0, (c - 1.0) * p0
    return np.minimum(a, b), np.maximum(a, b)
