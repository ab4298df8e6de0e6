"""The same controller step as `law.law_step` + `law.actuate`, in plain float arithmetic.

`law` is the readable statement of the law (numpy, one function per equation, new arrays
everywhere); at ~200 us a step it dominates a co-simulation whose plant step costs ~8 us.
`FastLaw` evaluates exactly the same equations, re-ordered for speed only:

- constant data is prepared once: M0, M0^-1 and allocation as row tuples, the design's
  per-interval data (xi_r, eta_ddot_r, tau_r, [A21 A22]) per nominal point;
- J, J^-1 and J_dot nu come from one set of sines and cosines, as scalars;
- Y = J M0^-1 Phi is never formed: tau_Theta = J (M0^-1 (Phi Theta_hat)) and
  Y^T s = Phi^T (M0^-T (J^T s)), with Phi's sparsity written out (see `regressor`);
- 3- and 6-vectors are Python floats; numpy only for the 6x12 and 12x12 products.

Results equal the pure law's to rounding (a test checks ~1e-12 relative over random steps);
the arithmetic is fixed, so runs are deterministic.
"""

from __future__ import annotations

import math

import numpy as np

from ..vehicle.kinematics import PITCH_SINGULARITY_MARGIN_RAD, check_pitch
from ..vehicle.params import N_THRUSTER_SLOTS, VehicleParams
from .design import Design
from .law import LawSettings
from .model import NominalModel

_SIN_MARGIN = math.sin(PITCH_SINGULARITY_MARGIN_RAD)
_PI = math.pi
_TWO_PI = 2.0 * math.pi


def _rows(matrix: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(row) for row in np.asarray(matrix, dtype=float).tolist())


class FastLaw:
    """Precomputed constants and one `step` (see the module docstring)."""

    def __init__(
        self,
        design: Design,
        model: NominalModel,
        params: VehicleParams,
        settings: LawSettings,
        allocation: np.ndarray,
        installed: np.ndarray,
    ) -> None:
        self.design = design
        self._M = _rows(model.mass)
        self._Minv = _rows(model.mass_inv)
        self._MinvT = _rows(np.asarray(model.mass_inv).T)
        self._alloc = _rows(allocation)
        self._slots = tuple(int(k) for k in np.flatnonzero(installed))
        self._omega_max = float(params.omega_max_rad_s)
        self._c_th = float(params.c_th_n_s2)
        self._max_thrust = float(params.max_thrust_n)
        self._half_gamma = 0.5 * float(settings.gamma)
        self._dt = float(settings.dt_s)
        self._dt_gain = tuple((self._dt * settings.adaptation_gain).tolist())
        self._measured = settings.acceleration_source == "measured"
        if settings.projects:
            self._box = tuple(zip(self._dt_gain, settings.theta_lower.tolist(),
                                  settings.theta_upper.tolist()))
        else:
            self._box = None
        # Per nominal point: xi_r (as eta_r and eta_dot_r), eta_ddot_r, tau_r, [A21 A22].
        self._eta_i = design.xi_r[:, :6].tolist()
        self._eta_dot_i = design.xi_r[:, 6:].tolist()
        self._eta_ddot_i = design.eta_ddot_r.tolist()
        self._tau_r_i = design.tau_r.tolist()
        self._A_i = [np.ascontiguousarray(np.hstack([a21, a22]))
                     for a21, a22 in zip(design.A21, design.A22)]
        self._W_inv = np.ascontiguousarray(design.W_inv)

    def step(self, t_s, eta, nu, theta_hat, nu_prev, trajectory):
        """One evaluation at (t_s, eta, nu) with the estimate theta_hat (18 floats) and the
        last nu (6 floats or None, used by 'measured').

        Returns (interval, eta_err, eta_dot_err, tau_r, tau_ff, tau_fb, tau_theta, tau_breve,
        v1, theta_next, tau_body, commands, thrust_n, n_saturated): lists of floats (tau_r is
        the design's, do not modify it); theta_next is the updated and projected estimate
        (the caller decides whether to freeze it).
        """
        x, y, z, phi, th, psi = eta
        u, v, w, p, q, r = nu
        cphi, sphi = math.cos(phi), math.sin(phi)
        cth, sth = math.cos(th), math.sin(th)
        cpsi, spsi = math.cos(psi), math.sin(psi)
        if abs(cth) < _SIN_MARGIN:
            check_pitch(th)  # raises SingularityError, as euler_rate_matrix does
        tth = math.tan(th)
        # R (Fossen Eq. 2.18), T (Eq. 2.28), T^-1 (Eq. 2.29).
        r00 = cpsi * cth
        r01 = -spsi * cphi + cpsi * sth * sphi
        r02 = spsi * sphi + cpsi * cphi * sth
        r10 = spsi * cth
        r11 = cpsi * cphi + sphi * sth * spsi
        r12 = -cpsi * sphi + sth * spsi * cphi
        r20 = -sth
        r21 = cth * sphi
        r22 = cth * cphi
        t01, t02 = sphi * tth, cphi * tth
        t21, t22 = sphi / cth, cphi / cth
        ti12, ti22 = cth * sphi, cth * cphi
        # eta_dot = J nu.
        xd = r00 * u + r01 * v + r02 * w
        yd = r10 * u + r11 * v + r12 * w
        zd = r20 * u + r21 * v + r22 * w
        phid = p + t01 * q + t02 * r
        thd = cphi * q - sphi * r
        psid = t21 * q + t22 * r

        eta_r, eta_dot_r, eta_ddot_r = trajectory.evaluate(t_s)
        er = eta_r.tolist()
        edr = eta_dot_r.tolist()
        eddr = eta_ddot_r.tolist()
        i = self.design.interval_index(t_s)

        # Tracking errors (angles wrapped, as law.tracking_errors).
        eta_err = [
            er[0] - x, er[1] - y, er[2] - z,
            (er[3] - phi + _PI) % _TWO_PI - _PI,
            (er[4] - th + _PI) % _TWO_PI - _PI,
            (er[5] - psi + _PI) % _TWO_PI - _PI,
        ]
        eta_dot_err = [edr[0] - xd, edr[1] - yd, edr[2] - zd, edr[3] - phid, edr[4] - thd,
                       edr[5] - psid]

        # Eq. 24: tau_ff = delta eta_ddot_r - [A21 A22] delta xi_r.
        ei, edi, eddi = self._eta_i[i], self._eta_dot_i[i], self._eta_ddot_i[i]
        d_xi = np.array([er[0] - ei[0], er[1] - ei[1], er[2] - ei[2], er[3] - ei[3],
                         er[4] - ei[4], er[5] - ei[5], edr[0] - edi[0], edr[1] - edi[1],
                         edr[2] - edi[2], edr[3] - edi[3], edr[4] - edi[4], edr[5] - edi[5]])
        n0, n1, n2, n3, n4, n5 = (self._A_i[i] @ d_xi).tolist()
        tau_ff = [(eddr[0] - eddi[0]) - n0, (eddr[1] - eddi[1]) - n1, (eddr[2] - eddi[2]) - n2,
                  (eddr[3] - eddi[3]) - n3, (eddr[4] - eddi[4]) - n4, (eddr[5] - eddi[5]) - n5]
        tau_r = self._tau_r_i[i]

        # s = B^T W^-1 xi_err, v1 = xi_err^T W^-1 xi_err.
        xi_err = np.array(eta_err + eta_dot_err)
        w_xi = self._W_inv @ xi_err
        v1 = float(xi_err @ w_xi)
        s0, s1, s2, s3, s4, s5 = w_xi[6:].tolist()
        hg = self._half_gamma
        tau_fb = [hg * s0, hg * s1, hg * s2, hg * s3, hg * s4, hg * s5]

        # Regressor acceleration nu_dot.
        if self._measured and nu_prev is not None:
            dt = self._dt
            a0, a1, a2, a3, a4, a5 = ((u - nu_prev[0]) / dt, (v - nu_prev[1]) / dt,
                                      (w - nu_prev[2]) / dt, (p - nu_prev[3]) / dt,
                                      (q - nu_prev[4]) / dt, (r - nu_prev[5]) / dt)
        else:
            # nu_dot = J^-1 (eta_ddot_r - J_dot nu); J_dot nu = [R (omega x v); dT omega].
            cx = q * w - r * v
            cy = r * u - p * w
            cz = p * v - q * u
            sec2 = 1.0 / (cth * cth)
            sth_cth = sth / cth
            d01 = cphi * phid * sth_cth + sphi * sec2 * thd
            d02 = -sphi * phid * sth_cth + cphi * sec2 * thd
            d11 = -sphi * phid
            d12 = -cphi * phid
            d21 = cphi * phid / cth + sphi * sth * sec2 * thd
            d22 = -sphi * phid / cth + cphi * sth * sec2 * thd
            b0 = eddr[0] - (r00 * cx + r01 * cy + r02 * cz)
            b1 = eddr[1] - (r10 * cx + r11 * cy + r12 * cz)
            b2 = eddr[2] - (r20 * cx + r21 * cy + r22 * cz)
            b3 = eddr[3] - (d01 * q + d02 * r)
            b4 = eddr[4] - (d11 * q + d12 * r)
            b5 = eddr[5] - (d21 * q + d22 * r)
            a0 = r00 * b0 + r10 * b1 + r20 * b2
            a1 = r01 * b0 + r11 * b1 + r21 * b2
            a2 = r02 * b0 + r12 * b1 + r22 * b2
            a3 = b3 - sth * b5
            a4 = cphi * b4 + ti12 * b5
            a5 = -sphi * b4 + ti22 * b5

        # tau_Theta = J M0^-1 (Phi Theta_hat) (Eq. 44); Phi as in `regressor`.
        (m0, m1, m2, m3, m4, m5, l0, l1, l2, l3, l4, l5,
         k0, k1, k2, k3, k4, k5) = theta_hat
        au, av, aw = u * m0, v * m1, w * m2  # v_lin . m_lin
        bp, bq, br = p * m3, q * m4, r * m5  # omega . m_ang
        f0 = -(q * aw - r * av) - a0 * m0 - u * l0 - abs(u) * u * k0
        f1 = -(r * au - p * aw) - a1 * m1 - v * l1 - abs(v) * v * k1
        f2 = -(p * av - q * au) - a2 * m2 - w * l2 - abs(w) * w * k2
        f3 = -(v * aw - w * av) - (q * br - r * bq) - a3 * m3 - p * l3 - abs(p) * p * k3
        f4 = -(w * au - u * aw) - (r * bp - p * br) - a4 * m4 - q * l4 - abs(q) * q * k4
        f5 = -(u * av - v * au) - (p * bq - q * bp) - a5 * m5 - r * l5 - abs(r) * r * k5
        g0, g1, g2, g3, g4, g5 = [
            c0 * f0 + c1 * f1 + c2 * f2 + c3 * f3 + c4 * f4 + c5 * f5
            for c0, c1, c2, c3, c4, c5 in self._Minv
        ]
        tau_theta = [
            r00 * g0 + r01 * g1 + r02 * g2,
            r10 * g0 + r11 * g1 + r12 * g2,
            r20 * g0 + r21 * g1 + r22 * g2,
            g3 + t01 * g4 + t02 * g5,
            cphi * g4 - sphi * g5,
            t21 * g4 + t22 * g5,
        ]
        tau_breve = [a + b + c + d for a, b, c, d in zip(tau_r, tau_ff, tau_fb, tau_theta)]

        # Theta_hat + dt Gamma Phi^T M0^-T J^T s (Eq. 42), then the projection.
        j0 = r00 * s0 + r10 * s1 + r20 * s2
        j1 = r01 * s0 + r11 * s1 + r21 * s2
        j2 = r02 * s0 + r12 * s1 + r22 * s2
        j3 = s3
        j4 = t01 * s3 + cphi * s4 + t21 * s5
        j5 = t02 * s3 - sphi * s4 + t22 * s5
        h0, h1, h2, h3, h4, h5 = [
            c0 * j0 + c1 * j1 + c2 * j2 + c3 * j3 + c4 * j4 + c5 * j5
            for c0, c1, c2, c3, c4, c5 in self._MinvT
        ]
        # Phi^T h: added mass (omega x h_lin + v x h_ang, omega x h_ang), damping (diagonal).
        phi_t_h = (
            u * ((q * h2 - r * h1) + (v * h5 - w * h4)) - a0 * h0,
            v * ((r * h0 - p * h2) + (w * h3 - u * h5)) - a1 * h1,
            w * ((p * h1 - q * h0) + (u * h4 - v * h3)) - a2 * h2,
            p * (q * h5 - r * h4) - a3 * h3,
            q * (r * h3 - p * h5) - a4 * h4,
            r * (p * h4 - q * h3) - a5 * h5,
            -u * h0, -v * h1, -w * h2, -p * h3, -q * h4, -r * h5,
            -abs(u) * u * h0, -abs(v) * v * h1, -abs(w) * w * h2,
            -abs(p) * p * h3, -abs(q) * q * h4, -abs(r) * r * h5,
        )
        if self._box is None:
            theta_next = [th_k + dg * y for th_k, dg, y in zip(theta_hat, self._dt_gain, phi_t_h)]
        else:
            theta_next = []
            for th_k, y, (dg, lo, hi) in zip(theta_hat, phi_t_h, self._box):
                th_k = th_k + dg * y
                theta_next.append(lo if th_k < lo else (hi if th_k > hi else th_k))

        # Actuation: tau = M0 J^-1 tau_breve, thrusts = allocation tau, inverse thrust curve.
        tb0, tb1, tb2, tb3, tb4, tb5 = tau_breve
        e0 = r00 * tb0 + r10 * tb1 + r20 * tb2
        e1 = r01 * tb0 + r11 * tb1 + r21 * tb2
        e2 = r02 * tb0 + r12 * tb1 + r22 * tb2
        e3 = tb3 - sth * tb5
        e4 = cphi * tb4 + ti12 * tb5
        e5 = -sphi * tb4 + ti22 * tb5
        tau_body = [
            c0 * e0 + c1 * e1 + c2 * e2 + c3 * e3 + c4 * e4 + c5 * e5
            for c0, c1, c2, c3, c4, c5 in self._M
        ]
        w0, w1, w2, w3, w4, w5 = tau_body
        commands = [0.0] * N_THRUSTER_SLOTS
        thrust = [0.0] * N_THRUSTER_SLOTS
        n_saturated = 0
        fmax, wmax, cth_n = self._max_thrust, self._omega_max, self._c_th
        for slot, (c0, c1, c2, c3, c4, c5) in zip(self._slots, self._alloc):
            demand = c0 * w0 + c1 * w1 + c2 * w2 + c3 * w3 + c4 * w4 + c5 * w5
            raw = math.sqrt(abs(demand) / fmax)
            if raw > 1.0:
                n_saturated += 1
                raw = 1.0
            if demand < 0.0:
                raw = -raw
            elif demand == 0.0:
                raw = 0.0
            commands[slot] = raw
            omega = raw * wmax
            thrust[slot] = cth_n * omega * abs(omega)
        return (i, eta_err, eta_dot_err, tau_r, tau_ff, tau_fb, tau_theta,
                tau_breve, v1, theta_next, tau_body, commands, thrust, n_saturated)
