"""The online SQS-adaptive law (paper, Secs. 4-5), as pure functions: state in, new state out.

At time t in the interval of nominal point i (t_i <= t < t_{i+1}), with errors
eta_err = eta_r - eta (angles wrapped to the smallest signed angle: psi from a real vehicle is
wrapped, the helix's psi_r is not) and eta_dot_err = eta_dot_r - J(eta) nu:

    tau_breve = tau_r(t_i) + tau_ff + tau_fb + tau_Theta [+ tau_d]           (Eqs. 32, 40)
    tau_r(t_i) = eta_ddot_r(t_i) - A2(xi_r(t_i))                              (Eq. 20, offline)
    tau_ff     = delta eta_ddot_r - [A21_i A22_i] delta xi_r                  (Eq. 24)
                 (deltas = reference at t minus reference at t_i)
    tau_fb     = (gamma/2) B^T W^-1 xi_err = (gamma/2)(eta_err + eta_dot_err) (paper's W)
    tau_Theta  = Y Theta_hat [+ Y_B delta_B_hat],  Y = J M0^-1 Phi            (Eq. 44)
    Theta_hat_dot = Gamma Y^T B^T W^-1 xi_err                                  (Eq. 42)
                 (stepped by Euler or normalized, with optional e-modification and
                 projection onto a box of Theta, see below; delta_B_hat: our restoring
                 parameter, tau_d: our disturbance term)

Signs. The true vehicle is M0 nu_dot + n0 + Phi Theta = tau (see `regressor`), so
eta_ddot = A2(xi) + tau_breve - Y Theta: adding +Y Theta_hat cancels the model error as
Theta_hat -> Theta. With V = xi_err^T W^-1 xi_err + Theta_tilde^T Gamma^-1 Theta_tilde and
Theta_tilde = Theta - Theta_hat, the cross term 2 (B^T W^-1 xi_err)^T Y Theta_tilde is cancelled
by the update law above.

Regressor acceleration. Phi needs nu_dot. The default ("reference") is the acceleration
that realizes the reference, nu_dot = J^-1 (eta_ddot_r - J_dot nu): noise-free, and in our
prototype stable at Gamma = 2e3 I, where a backward difference of the measured nu
("measured", kept as an option) made the loop diverge (it feeds the controller's own
high-frequency output back into Phi).

Regressor state (`regressor_state`). "measured" (the paper's, the default): Y = J(eta) M0^-1
Phi(nu, nu_dot) at the measured state. "reference" (our option, Sadegh & Horowitz's desired
compensation, IJRR 1990): Y_r = J(eta_r) M0^-1 Phi(nu_r, nu_dot_r), nu_r = J(eta_r)^-1 eta_dot_r,
nu_dot_r its acceleration, and the restoring and disturbance columns at eta_r, for tau_Theta and
the update alike. Y_r carries no sensor noise, so noise cannot bias Y^T s; the rest,
(Y - Y_r) Theta, vanishes with the tracking error and is dominated by the feedback near the
reference (a local result).

The discrete update (`adaptation_update`). The law runs at the controller period dt; tau_Theta
uses the estimate before the update (as the paper's Eq. 44 does). Two ways to step Eq. 42:

- "euler", the paper's: Theta_hat+ = Theta_hat + dt Gamma Y^T s (explicit Euler).
- "normalized" (our default): Theta_hat+ = Theta_hat + dt Gamma Y^T (I6 + alpha Y Gamma Y^T)^-1 s,
  alpha = (4 / gamma)^2: forward Euler of the normalized law
  Theta_hat_dot = Gamma Y^T N^-1 s, N = I + alpha Y Gamma Y^T (a matrix normalizing signal, as in
  the normalized and hybrid adaptive laws of Ioannou & Sun, "Robust Adaptive Control", Ch. 4).
  Why it holds: near the reference the error obeys s_dot = -(gamma/2) s + Y Theta_tilde and
  Theta_tilde_dot = -Gamma Y^T s, a second-order loop whose squared natural frequencies are the
  eigenvalues of Y Gamma Y^T. They grow with the velocities in Phi (up to ~1e6 s^-2 in a
  transient at Gamma = 2e3), and forward Euler at dt = 10 ms is unstable once
  dt lambda_max(Y Gamma Y^T) exceeds about gamma / 2 (measured: it diverges from 1 m of
  initial error). The normalization maps each eigenvalue l to l / (1 + alpha l) < (gamma/4)^2:
  the adaptation loop is never faster than critically damped against the feedback's rate
  gamma / 2, whatever dt Gamma Phi^T Phi is, and its forward Euler is stable whenever the
  feedback's own is (dt gamma < 4). Where alpha Y Gamma Y^T << I (steady tracking at the
  paper's gains) it is the paper's update. N is 6 x 6, solved by Cholesky.

Robust modification, e-modification (Narendra & Annaswamy 1987; Ioannou & Sun Ch. 8), our
addition: the update leaks Theta_hat towards the nominal model (Theta = 0) at a rate
proportional to |s|,

    Theta_hat_dot = Gamma (Y^T N^-1 s - nu_e |s| Sigma Theta_hat),  Sigma = diag(1 / p0_k^2),

p0_k the k-th nominal derivative (`regressor.theta_scale`). In relative errors
theta_k = Theta_k / |p0_k| it is the textbook e-modification, theta_dot = Gamma_theta (Ybar^T s -
nu_e |s| theta) with Ybar = Y diag(|p0|) and Gamma_theta = Gamma / p0^2, so nu_e (m/s^2) compares
with the acceleration a unit relative error makes: a direction whose regressor moves the
vehicle by much less than nu_e per unit error is pulled back to the nominal model instead of
drifting, one the trajectory excites (~3e-2 m/s^2 per unit error on the helix) hardly. The
leakage is stepped implicitly (Theta_hat+ = (Theta_hat + increment) / (1 + dt Gamma_k nu_e
|s| Sigma_k)), so it is stable at any rate. It is what keeps Theta_hat bounded under sensor
noise, whose correlation between the measured nu in Phi and in s otherwise drives the
unexcited damping estimates (roll, pitch) towards negative damping.

Restoring adaptation (our addition, off unless `restoring_gain` is given): the buoyancy
error delta_B = B - B0 (N) is one more parameter of the vehicle, linear in the model through
phi_B(eta) = dg/dB (`regressor.restoring_regressor`, Fossen Eq. 4.6). With Y_B = J M0^-1 phi_B
it joins Theta in everything: tau_Theta = Y Theta_hat + Y_B delta_B_hat, the same Lyapunov
cross term, hence the same update (stacked, one normalization N), its own gain Gamma_B, the
e-modification with the weight 1 / B0^2 and a box 0 <= B <= c B0 from the same prior.

Disturbance adaptation (our addition, off unless `disturbance_gain` is given): d = [f_NED;
m_body] with Y_d = J M0^-1 Phi_d (`regressor.disturbance_regressor`) is estimated by the same
update, stacked with Theta (one normalization N over both), gain Gamma_d, no leakage, and
tau_d = Y_d d_hat is added to tau_breve.

Parameter projection (our addition, not in the paper). If the settings hold a box
[theta_lower, theta_upper] (from prior knowledge of the physics, see `regressor.theta_box`),
each component of the update is clipped to it:

    Theta_hat+ = Pr( Theta_hat + increment ),  Pr = componentwise clip to the box.

This is the projection modification of Ioannou & Sun, "Robust Adaptive Control" (1996),
Sec. 8.5: keep Theta_hat in a known convex set S that contains the true Theta. For a diagonal
Gamma the projection onto a box in the Gamma^-1-weighted norm is the componentwise clip, and
projecting onto a convex set that contains Theta is non-expansive in that norm: the projected
step never has a larger Theta_tilde^T Gamma^-1 Theta_tilde than the unprojected one, so the
Lyapunov argument above is kept, and Theta_hat is bounded whatever the tracking error does.
d_hat has its own box, what the thrusters can hold (`regressor.disturbance_box`).

Actuation: tau = M0 J^-1 tau_breve, thrusts = allocation tau, commands = inverse thrust curve,
saturated to [-1, 1].
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import ConfigError, NonFiniteError
from ..trajectory import Trajectory
from ..vehicle.kinematics import (
    STATE_NAMES,
    euler_rate_matrix_inverse,
    jacobian,
    jacobian_derivative,
    jacobian_inverse,
    rotation_body_to_ned,
    wrap_angle,
)
from ..vehicle.params import N_THRUSTER_SLOTS, VehicleParams
from ..vehicle.thrusters import command_from_thrust, thrust_from_command
from .offline_design import Design
from .model import NominalModel
from .regressor import (
    N_DISTURBANCE, N_RESTORING, N_THETA, disturbance_regressor, regressor, restoring_regressor,
)

ACCELERATION_SOURCES = ("reference", "measured")
REGRESSOR_STATES = ("measured", "reference")
ADAPTATION_UPDATES = ("normalized", "euler")
# The normalized update caps the adaptation loop's natural frequency at gamma / NORMALIZATION_RATIO.
NORMALIZATION_RATIO = 4.0


def _vector(value, n: int, name: str, allow_none: bool = False) -> np.ndarray | None:
    if value is None and allow_none:
        return None
    array = np.array(value, dtype=float)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,) or np.any(np.isnan(array)):
        raise ConfigError(f"controller: '{name}' must be a scalar or {n} values")
    array.setflags(write=False)
    return array


def _box(lower, upper, n: int, what: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    if (lower is None) != (upper is None):
        raise ConfigError(f"controller: give both lower and upper bounds of the {what} box, or neither")
    if lower is None:
        return None, None
    lo = np.array(lower, dtype=float)
    hi = np.array(upper, dtype=float)
    if lo.shape != (n,) or hi.shape != (n,) or np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
        raise ConfigError(f"controller: the {what} box must be {n} lower <= upper bounds")
    lo.setflags(write=False)
    hi.setflags(write=False)
    return lo, hi


@dataclasses.dataclass(frozen=True)
class LawSettings:
    """gamma (feedback gain), adaptation_gain = diag(Gamma) (18), dt_s, acceleration_source;
    theta_lower, theta_upper (18 each, or both None): the projection box of Theta_hat
    (None: no projection, the paper's law); update: "euler" (the paper's, the default here)
    or "normalized"; e_modification: nu_e >= 0 (m/s^2, 0: none) with leakage_scale (18: the
    a-priori size |p0_k| of each Theta_k, Sigma = diag(1 / scale^2); default ones);
    restoring_gain: Gamma_B of the buoyancy error delta_B, or None for no restoring estimate,
    with buoyancy_centre_m (r_b, 3; default the CO), restoring_scale (|B0|: Sigma = 1 /
    B0^2) and its box restoring_lower, restoring_upper (floats, or None);
    disturbance_gain: diag(Gamma_d) (6), or None for no disturbance estimate, with its box
    disturbance_lower, disturbance_upper (6 each, or None). The estimates are stacked in this
    order: Theta (18), delta_B (1, if estimated), d (6, if estimated)."""

    gamma: float
    adaptation_gain: np.ndarray
    dt_s: float
    acceleration_source: str = "reference"
    regressor_state: str = "measured"
    theta_lower: np.ndarray | None = None
    theta_upper: np.ndarray | None = None
    update: str = "euler"
    e_modification: float = 0.0
    leakage_scale: np.ndarray | None = None
    disturbance_gain: np.ndarray | None = None
    disturbance_lower: np.ndarray | None = None
    disturbance_upper: np.ndarray | None = None
    restoring_gain: float | None = None
    buoyancy_centre_m: np.ndarray | None = None
    restoring_scale: float = 1.0
    restoring_lower: float | None = None
    restoring_upper: float | None = None

    def __post_init__(self) -> None:
        gain = _vector(self.adaptation_gain, N_THETA, "adaptation_gain")
        if not np.all(np.isfinite(gain)) or np.any(gain < 0):
            raise ConfigError(
                f"controller: 'adaptation_gain' must be a non-negative scalar or {N_THETA} values"
            )
        object.__setattr__(self, "adaptation_gain", gain)
        if not (np.isfinite(self.gamma) and self.gamma > 0):
            raise ConfigError(f"controller: 'gamma' must be positive, got {self.gamma!r}")
        if not (np.isfinite(self.dt_s) and self.dt_s > 0):
            raise ConfigError(f"controller: 'dt_s' must be positive, got {self.dt_s!r}")
        if self.acceleration_source not in ACCELERATION_SOURCES:
            raise ConfigError(
                f"controller: 'acceleration_source' must be one of {ACCELERATION_SOURCES}, "
                f"got {self.acceleration_source!r}"
            )
        if self.regressor_state not in REGRESSOR_STATES:
            raise ConfigError(
                f"controller: 'regressor_state' must be one of {', '.join(REGRESSOR_STATES)}, "
                f"got {self.regressor_state!r}"
            )
        if self.regressor_state == "reference" and self.acceleration_source == "measured":
            raise ConfigError("controller: regressor_state = \"reference\" evaluates the regressor on the reference, "
                              "its acceleration included; it cannot take acceleration_source = \"measured\"")
        if self.update not in ADAPTATION_UPDATES:
            raise ConfigError(
                f"controller: 'adaptation_update' must be one of {ADAPTATION_UPDATES}, got {self.update!r}"
            )
        if not (np.isfinite(self.e_modification) and self.e_modification >= 0):
            raise ConfigError(f"controller: 'e_modification' must be >= 0, got {self.e_modification!r}")
        scale = _vector(np.ones(N_THETA) if self.leakage_scale is None else self.leakage_scale,
                        N_THETA, "leakage_scale")
        if not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise ConfigError("controller: the leakage scales must be positive")
        object.__setattr__(self, "leakage_scale", scale)
        lower, upper = _box(self.theta_lower, self.theta_upper, N_THETA, "Theta")
        object.__setattr__(self, "theta_lower", lower)
        object.__setattr__(self, "theta_upper", upper)
        d_gain = _vector(self.disturbance_gain, N_DISTURBANCE, "disturbance_gain", allow_none=True)
        if d_gain is not None and (not np.all(np.isfinite(d_gain)) or np.any(d_gain < 0)):
            raise ConfigError("controller: 'disturbance_gain' must be >= 0")
        object.__setattr__(self, "disturbance_gain", d_gain)
        d_lower, d_upper = _box(self.disturbance_lower, self.disturbance_upper, N_DISTURBANCE, "disturbance")
        object.__setattr__(self, "disturbance_lower", d_lower)
        object.__setattr__(self, "disturbance_upper", d_upper)
        if self.restoring_gain is not None:
            b_gain = float(self.restoring_gain)
            if not (math.isfinite(b_gain) and b_gain >= 0):
                raise ConfigError("controller: the restoring gain must be >= 0")
            object.__setattr__(self, "restoring_gain", b_gain)
        r_b = _vector(np.zeros(3) if self.buoyancy_centre_m is None else self.buoyancy_centre_m, 3,
                      "buoyancy_centre_m")
        if not np.all(np.isfinite(r_b)):
            raise ConfigError("controller: the centre of buoyancy must be finite")
        object.__setattr__(self, "buoyancy_centre_m", r_b)
        if not (math.isfinite(self.restoring_scale) and self.restoring_scale > 0):
            raise ConfigError("controller: the restoring scale must be positive")
        b_lower, b_upper = _box(None if self.restoring_lower is None else [self.restoring_lower],
                                None if self.restoring_upper is None else [self.restoring_upper],
                                N_RESTORING, "restoring")
        object.__setattr__(self, "restoring_lower", None if b_lower is None else float(b_lower[0]))
        object.__setattr__(self, "restoring_upper", None if b_upper is None else float(b_upper[0]))

    @property
    def projects(self) -> bool:
        """True if Theta_hat is projected onto a box."""
        return self.theta_lower is not None

    @property
    def estimates_disturbance(self) -> bool:
        return self.disturbance_gain is not None

    @property
    def estimates_restoring(self) -> bool:
        return self.restoring_gain is not None

    @property
    def normalization(self) -> float:
        """alpha of N = I + alpha Y Gamma Y^T: (4 / gamma)^2 for "normalized", 0 for "euler"."""
        return (NORMALIZATION_RATIO / self.gamma) ** 2 if self.update == "normalized" else 0.0

    def _groups(self) -> list[tuple[int, np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray]]:
        """(size, gain, lower, upper, leakage weight) of each estimated group, in stack order."""
        groups = [(N_THETA, self.adaptation_gain, self.theta_lower, self.theta_upper,
                   1.0 / self.leakage_scale**2)]
        if self.estimates_restoring:
            box = (None, None) if self.restoring_lower is None else \
                (np.array([self.restoring_lower]), np.array([self.restoring_upper]))
            groups.append((N_RESTORING, np.array([self.restoring_gain]), *box,
                           np.array([1.0 / self.restoring_scale**2])))
        if self.estimates_disturbance:
            groups.append((N_DISTURBANCE, self.disturbance_gain, self.disturbance_lower,
                           self.disturbance_upper, np.zeros(N_DISTURBANCE)))
        return groups

    def estimate_gain(self) -> np.ndarray:
        """diag(Gamma) of every estimate: Theta's 18, then Gamma_B and the disturbance's 6 if
        estimated."""
        return np.concatenate([g[1] for g in self._groups()])

    def leakage_weights(self) -> np.ndarray:
        """Sigma of the e-modification for every estimate (1 / B0^2 for delta_B, 0 for the
        disturbance's)."""
        return np.concatenate([g[4] for g in self._groups()])

    def estimate_box(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(lower, upper) of every estimate (-inf / inf where unbounded), or (None, None)."""
        groups = self._groups()
        if all(g[2] is None for g in groups):
            return None, None
        return (np.concatenate([np.full(g[0], -np.inf) if g[2] is None else g[2] for g in groups]),
                np.concatenate([np.full(g[0], np.inf) if g[3] is None else g[3] for g in groups]))


@dataclasses.dataclass(frozen=True)
class LawState:
    """theta_hat (18): the parameter-error estimate; nu_prev: last nu (for 'measured');
    disturbance_hat (6): the disturbance estimate [f_NED (N); m_body (N m)] (zeros when the
    law estimates none); restoring_hat: the buoyancy-error estimate delta_B_hat (N; 0 when
    the law estimates none)."""

    theta_hat: np.ndarray
    nu_prev: np.ndarray | None = None
    disturbance_hat: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(N_DISTURBANCE))
    restoring_hat: float = 0.0

    @classmethod
    def initial(cls, theta_hat: np.ndarray | None = None,
                disturbance_hat: np.ndarray | None = None, restoring_hat: float = 0.0) -> "LawState":
        th = np.zeros(N_THETA) if theta_hat is None else np.array(theta_hat, dtype=float)
        if th.shape != (N_THETA,):
            raise ConfigError(f"controller: initial theta_hat must have {N_THETA} values")
        d = np.zeros(N_DISTURBANCE) if disturbance_hat is None else np.array(disturbance_hat, dtype=float)
        if d.shape != (N_DISTURBANCE,):
            raise ConfigError(f"controller: initial disturbance_hat must have {N_DISTURBANCE} values")
        if not math.isfinite(restoring_hat):
            raise ConfigError("controller: the initial restoring estimate must be finite")
        return cls(theta_hat=th, disturbance_hat=d, restoring_hat=float(restoring_hat))


@dataclasses.dataclass(frozen=True)
class LawTerms:
    """Every term of one evaluation of the law (accelerations in tau_breve units), and the
    regressor Y = J M0^-1 Phi (6 x 18) it used; tau_theta includes the restoring term
    Y_B delta_B_hat, whose column Y_B (6) is Y_restoring (None without restoring adaptation)."""

    interval: int
    eta_err: np.ndarray
    eta_dot_err: np.ndarray
    tau_r: np.ndarray
    tau_ff: np.ndarray
    tau_fb: np.ndarray
    tau_theta: np.ndarray
    tau_breve: np.ndarray
    v1: float
    tau_disturbance: np.ndarray
    Y: np.ndarray
    Y_restoring: np.ndarray | None = None


def tracking_errors(
    eta_r: np.ndarray, eta_dot_r: np.ndarray, eta: np.ndarray, eta_dot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(eta_r - eta with wrapped angles, eta_dot_r - eta_dot)."""
    eta_err = eta_r - eta
    eta_err[3:] = wrap_angle(eta_err[3:])
    return eta_err, eta_dot_r - eta_dot


def nominal_and_feedforward(
    design: Design, i: int, eta_r: np.ndarray, eta_dot_r: np.ndarray, eta_ddot_r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(tau_r(t_i), tau_ff): Eq. 20's stored input and Eq. 24's first-order correction."""
    d_eta = eta_r - design.xi_r[i, :6]
    d_eta_dot = eta_dot_r - design.xi_r[i, 6:]
    tau_ff = (eta_ddot_r - design.eta_ddot_r[i]) - design.A21[i] @ d_eta - design.A22[i] @ d_eta_dot
    return design.tau_r[i], tau_ff


def error_signal(design: Design, eta_err: np.ndarray, eta_dot_err: np.ndarray) -> np.ndarray:
    """s = B^T W^-1 xi_err (= eta_err + eta_dot_err for the paper's W)."""
    return design.W_inv[6:, :6] @ eta_err + design.W_inv[6:, 6:] @ eta_dot_err


def adaptation_update(
    theta_hat: np.ndarray, Y: np.ndarray, s: np.ndarray, adaptation_gain: np.ndarray, dt_s: float
) -> np.ndarray:
    """Theta_hat + dt Gamma Y^T s (explicit Euler of Eq. 42); a new array."""
    return theta_hat + dt_s * adaptation_gain * (Y.T @ s)


def adaptation_increment(
    Y: np.ndarray, s: np.ndarray, gain: np.ndarray, dt_s: float, normalization: float
) -> np.ndarray:
    """dt Gamma Y^T N^-1 s, N = I + normalization Y Gamma Y^T (N = I: explicit Euler of Eq. 42)."""
    if normalization == 0.0:
        return dt_s * gain * (Y.T @ s)
    N = np.eye(6) + normalization * ((Y * gain) @ Y.T)
    return dt_s * gain * (Y.T @ np.linalg.solve(N, s))


def leak(estimate: np.ndarray, gain: np.ndarray, weights: np.ndarray, e_modification: float,
         s: np.ndarray, dt_s: float) -> np.ndarray:
    """The e-modification, stepped implicitly: estimate / (1 + dt Gamma nu_e |s| Sigma)."""
    if e_modification == 0.0:
        return estimate
    return estimate / (1.0 + dt_s * gain * (e_modification * float(np.linalg.norm(s))) * weights)


def project_theta(
    theta_hat: np.ndarray, lower: np.ndarray | None, upper: np.ndarray | None
) -> np.ndarray:
    """Pr(Theta_hat): each component clipped to [lower, upper] (the discrete projection onto
    the box, Ioannou & Sun Sec. 8.5); unchanged (a copy) without a box. A new array."""
    if lower is None:
        return np.array(theta_hat, dtype=float)
    return np.minimum(np.maximum(theta_hat, lower), upper)


def count_at_bound(estimate: np.ndarray, lower: np.ndarray | None, upper: np.ndarray | None) -> int:
    """Components of `estimate` on a face of the box (a zero-width range, a pinned
    component, does not count)."""
    if lower is None:
        return 0
    free = lower < upper
    return int(np.count_nonzero(free & ((estimate <= lower) | (estimate >= upper))))


NON_FINITE_ESTIMATE = ("the adaptation update at t = {t_s:g} s would make an estimate non-finite; "
                       "refused, the estimates keep their last finite values")


def non_finite_state_error(t_s: float, eta, nu) -> NonFiniteError:
    """The error for a state with a NaN or infinite component, naming the first such."""
    values = [float(v) for v in (*eta, *nu)]
    name, value = next((n, v) for n, v in zip(STATE_NAMES, values) if not math.isfinite(v))
    return NonFiniteError(f"the controller was given a non-finite state at t = {t_s:g} s: {name} = {value}; "
                          "refused, the estimates keep their last finite values")


def law_step(
    t_s: float,
    eta: np.ndarray,
    nu: np.ndarray,
    state: LawState,
    design: Design,
    model: NominalModel,
    trajectory: Trajectory,
    settings: LawSettings,
) -> tuple[LawTerms, LawState]:
    """One evaluation of the law at (t_s, eta, nu); returns the terms and the next state."""
    eta = np.asarray(eta, dtype=float)
    nu = np.asarray(nu, dtype=float)
    if not (np.isfinite(eta).all() and np.isfinite(nu).all()):
        raise non_finite_state_error(t_s, eta, nu)
    J, J_inv = jacobian(eta), jacobian_inverse(eta)  # SingularityError near theta = +-90 deg
    eta_dot = J @ nu

    eta_r, eta_dot_r, eta_ddot_r = trajectory.evaluate(t_s)
    i = design.interval_index(t_s)
    eta_err, eta_dot_err = tracking_errors(eta_r, eta_dot_r, eta, eta_dot)
    tau_r, tau_ff = nominal_and_feedforward(design, i, eta_r, eta_dot_r, eta_ddot_r)
    s = error_signal(design, eta_err, eta_dot_err)
    tau_fb = 0.5 * settings.gamma * s

    if settings.regressor_state == "reference":  # desired compensation: Y on the reference alone
        eta_y = eta_r
        J_y, J_y_inv = jacobian(eta_r), jacobian_inverse(eta_r)
        nu_y = J_y_inv @ eta_dot_r
        nu_dot = J_y_inv @ (eta_ddot_r - jacobian_derivative(eta_r, nu_y) @ nu_y)
    else:
        eta_y, J_y, nu_y = eta, J, nu
        if settings.acceleration_source == "measured" and state.nu_prev is not None:
            nu_dot = (nu - state.nu_prev) / settings.dt_s
        else:
            nu_dot = J_inv @ (eta_ddot_r - jacobian_derivative(eta, nu) @ nu)
    J_M0_inv = J_y @ model.mass_inv
    Y = J_M0_inv @ regressor(nu_y, nu_dot)
    tau_theta = Y @ state.theta_hat  # Eq. 44
    columns, estimates = [Y], [state.theta_hat]
    Y_B = None
    if settings.estimates_restoring:  # the buoyancy error, one more parameter of Theta
        Y_B = J_M0_inv @ restoring_regressor(eta_y, settings.buoyancy_centre_m)
        tau_theta = tau_theta + Y_B * state.restoring_hat
        columns.append(Y_B[:, None])
        estimates.append(np.array([state.restoring_hat]))
    if settings.estimates_disturbance:
        Y_d = J_M0_inv @ disturbance_regressor(eta_y)
        tau_d = Y_d @ state.disturbance_hat
        columns.append(Y_d)
        estimates.append(state.disturbance_hat)
    else:
        tau_d = np.zeros(6)
    Y_all = np.hstack(columns)
    estimate = np.concatenate(estimates)
    tau_breve = tau_r + tau_ff + tau_fb + tau_theta + tau_d

    xi_err = np.concatenate([eta_err, eta_dot_err])
    v1 = float(xi_err @ design.W_inv @ xi_err)
    gain = settings.estimate_gain()
    increment = adaptation_increment(Y_all, s, gain, settings.dt_s, settings.normalization)
    lower, upper = settings.estimate_box()
    estimate = project_theta(
        leak(estimate + increment, gain, settings.leakage_weights(), settings.e_modification, s,
             settings.dt_s),
        lower, upper,
    )
    if not np.isfinite(estimate).all():
        raise NonFiniteError(NON_FINITE_ESTIMATE.format(t_s=t_s))
    n_b = N_RESTORING if settings.estimates_restoring else 0
    new_state = LawState(
        theta_hat=estimate[:N_THETA],
        nu_prev=nu.copy(),
        disturbance_hat=estimate[N_THETA + n_b:] if settings.estimates_disturbance else np.zeros(N_DISTURBANCE),
        restoring_hat=float(estimate[N_THETA]) if n_b else 0.0,
    )
    terms = LawTerms(
        interval=i, eta_err=eta_err, eta_dot_err=eta_dot_err, tau_r=tau_r.copy(), tau_ff=tau_ff,
        tau_fb=tau_fb, tau_theta=tau_theta, tau_breve=tau_breve, v1=v1, tau_disturbance=tau_d, Y=Y,
        Y_restoring=Y_B,
    )
    return terms, new_state


@dataclasses.dataclass(frozen=True)
class Actuation:
    """The body wrench and what the thrusters make of it (8 slots, zeros where uninstalled)."""

    tau_body: np.ndarray
    thrust_demand_n: np.ndarray
    commands: np.ndarray
    thrust_n: np.ndarray
    n_saturated: int


def actuate(
    model: NominalModel,
    params: VehicleParams,
    eta: np.ndarray,
    tau_breve: np.ndarray,
    allocation: np.ndarray,
    installed: np.ndarray,
) -> Actuation:
    """tau = M0 J^-1 tau_breve; thrusts = allocation tau; commands by the inverse thrust curve,
    saturated to [-1, 1]; thrust_n is what the saturated commands produce."""
    phi, theta, psi = eta[3], eta[4], eta[5]
    body = np.empty(6)
    body[:3] = rotation_body_to_ned(phi, theta, psi).T @ tau_breve[:3]
    body[3:] = euler_rate_matrix_inverse(phi, theta) @ tau_breve[3:]
    tau_body = model.mass @ body
    demand = np.zeros(N_THRUSTER_SLOTS)
    demand[installed] = allocation @ tau_body
    raw = command_from_thrust(params, demand)
    n_saturated = int(np.count_nonzero(np.abs(raw) > 1.0))
    commands = np.clip(raw, -1.0, 1.0)
    return Actuation(
        tau_body=tau_body,
        thrust_demand_n=demand,
        commands=commands,
        thrust_n=thrust_from_command(params, commands),
        n_saturated=n_saturated,
    )
