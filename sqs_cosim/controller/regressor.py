"""The regressor Phi: the unknown part of the hydrodynamic forces, linear in Theta.

Theta (18) = true - nominal of the diagonal hydrodynamic derivatives, in Fossen's signs and
the vehicle file's order:

    Theta = [d X_udot .. d N_rdot (6), d X_u .. d N_r (6), d X_u|u| .. d N_r|r| (6)].

With M_A = -diag(added mass) (Fossen Eq. 6.88), C_A(nu) its skew-symmetric Coriolis matrix
(Fossen Eq. 3.46, linear in M_A) and D(nu) = -diag(linear) - diag(quadratic)|nu|,

    (M - M0) nu_dot + (C_A - C_A0)(nu) nu + (D - D0)(nu) nu = Phi(nu, nu_dot) Theta,

so that the true vehicle M nu_dot + n(eta, nu) = tau reads M0 nu_dot + n0 + Phi Theta = tau.
Rigid-body and restoring terms are assumed known, so Phi does not depend on eta (no current).
For diagonal M_A = diag(m), C_A(nu) nu = [omega x (m_v . v); v x (m_v . v) + omega x (m_w . omega)]:
column k of d(C_A nu)/dm is v_k [S(omega) e_k; S(v) e_k] (k < 3) or omega_j [0; S(omega) e_j].
"""

from __future__ import annotations

import numpy as np

N_THETA = 18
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


def theta_error(true_params, nominal_params) -> np.ndarray:
    """Theta = true - nominal (18), the vector the adaptation estimates."""
    return np.concatenate(
        [
            true_params.added_mass - nominal_params.added_mass,
            true_params.linear_damping - nominal_params.linear_damping,
            true_params.quadratic_damping - nominal_params.quadratic_damping,
        ]
    )
