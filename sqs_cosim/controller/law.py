"""The online SQS-adaptive law (paper, Secs. 4-5), as pure functions: state in, new state out.

At time t in the interval of nominal point i (t_i <= t < t_{i+1}), with errors
eta_err = eta_r - eta (angles wrapped to the smallest signed angle: psi from a real vehicle is
wrapped, the helix's psi_r is not) and eta_dot_err = eta_dot_r - J(eta) nu:

    tau_breve = tau_r(t_i) + tau_ff + tau_fb + tau_Theta                     (Eqs. 32, 40)
    tau_r(t_i) = eta_ddot_r(t_i) - A2(xi_r(t_i))                              (Eq. 20, offline)
    tau_ff     = delta eta_ddot_r - [A21_i A22_i] delta xi_r                  (Eq. 24)
                 (deltas = reference at t minus reference at t_i)
    tau_fb     = (gamma/2) B^T W^-1 xi_err = (gamma/2)(eta_err + eta_dot_err) (paper's W)
    tau_Theta  = Y Theta_hat,  Y = J M0^-1 Phi                                (Eq. 44)
    Theta_hat_dot = Gamma Y^T B^T W^-1 xi_err                                  (Eq. 42)
                 (optionally projected onto a box of Theta, see below)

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

Theta_hat is integrated by explicit Euler with the controller period dt: tau_Theta uses the
estimate before the update. B^T W^-1 is taken from the design's W (= [I, I] for the paper's W).

Parameter projection (our addition, not in the paper). If the settings hold a box
[theta_lower, theta_upper] (from prior knowledge of the physics, see `regressor.theta_box`),
each component of the Euler update is clipped to it:

    Theta_hat+ = Pr( Theta_hat + dt Gamma Y^T s ),  Pr = componentwise clip to the box.

This is the projection modification of Ioannou & Sun, "Robust Adaptive Control" (1996),
Sec. 8.5: keep Theta_hat in a known convex set S that contains the true Theta. For a diagonal
Gamma the projection onto a box in the Gamma^-1-weighted norm is the componentwise clip, and
projecting onto a convex set that contains Theta is non-expansive in that norm: the projected
step never has a larger Theta_tilde^T Gamma^-1 Theta_tilde than the unprojected one, so the
Lyapunov argument above is kept, and Theta_hat is bounded whatever the tracking error does,
e.g. while the thrusters saturate and the wrench asked for is not delivered (a case the
paper's analysis leaves out).

Actuation: tau = M0 J^-1 tau_breve, thrusts = allocation tau, commands = inverse thrust curve,
saturated to [-1, 1].
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ConfigError
from ..trajectory import Trajectory
from ..vehicle.kinematics import (
    euler_rate_matrix,
    euler_rate_matrix_inverse,
    jacobian_derivative,
    rotation_body_to_ned,
    wrap_angle,
)
from ..vehicle.params import N_THRUSTER_SLOTS, VehicleParams
from ..vehicle.thrusters import command_from_thrust, thrust_from_command
from .offline_design import Design
from .model import NominalModel
from .regressor import N_THETA, regressor

ACCELERATION_SOURCES = ("reference", "measured")


@dataclasses.dataclass(frozen=True)
class LawSettings:
    """gamma (feedback gain), adaptation_gain = diag(Gamma) (18), dt_s, acceleration_source;
    theta_lower, theta_upper (18 each, or both None): the projection box of Theta_hat
    (None: no projection, the paper's law)."""

    gamma: float
    adaptation_gain: np.ndarray
    dt_s: float
    acceleration_source: str = "reference"
    theta_lower: np.ndarray | None = None
    theta_upper: np.ndarray | None = None

    def __post_init__(self) -> None:
        gain = np.array(self.adaptation_gain, dtype=float)
        if gain.ndim == 0:
            gain = np.full(N_THETA, float(gain))
        if gain.shape != (N_THETA,) or not np.all(np.isfinite(gain)) or np.any(gain < 0):
            raise ConfigError(
                f"controller: 'adaptation_gain' must be a non-negative scalar or {N_THETA} values"
            )
        gain.setflags(write=False)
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
        if (self.theta_lower is None) != (self.theta_upper is None):
            raise ConfigError("controller: give both theta_lower and theta_upper, or neither")
        if self.theta_lower is not None:
            lower = np.array(self.theta_lower, dtype=float)
            upper = np.array(self.theta_upper, dtype=float)
            if (lower.shape != (N_THETA,) or upper.shape != (N_THETA,) or np.any(np.isnan(lower))
                    or np.any(np.isnan(upper)) or np.any(lower > upper)):
                raise ConfigError(
                    f"controller: the Theta box must be {N_THETA} lower <= upper bounds"
                )
            lower.setflags(write=False)
            upper.setflags(write=False)
            object.__setattr__(self, "theta_lower", lower)
            object.__setattr__(self, "theta_upper", upper)

    @property
    def projects(self) -> bool:
        """True if Theta_hat is projected onto a box."""
        return self.theta_lower is not None


@dataclasses.dataclass(frozen=True)
class LawState:
    """theta_hat (18): the parameter-error estimate; nu_prev: last nu (for 'measured')."""

    theta_hat: np.ndarray
    nu_prev: np.ndarray | None = None

    @classmethod
    def initial(cls, theta_hat: np.ndarray | None = None) -> "LawState":
        th = np.zeros(N_THETA) if theta_hat is None else np.array(theta_hat, dtype=float)
        if th.shape != (N_THETA,):
            raise ConfigError(f"controller: initial theta_hat must have {N_THETA} values")
        return cls(theta_hat=th)


@dataclasses.dataclass(frozen=True)
class LawTerms:
    """Every term of one evaluation of the law (accelerations in tau_breve units)."""

    interval: int
    eta_err: np.ndarray
    eta_dot_err: np.ndarray
    tau_r: np.ndarray
    tau_ff: np.ndarray
    tau_fb: np.ndarray
    tau_theta: np.ndarray
    tau_breve: np.ndarray
    v1: float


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


def project_theta(
    theta_hat: np.ndarray, lower: np.ndarray | None, upper: np.ndarray | None
) -> np.ndarray:
    """Pr(Theta_hat): each component clipped to [lower, upper] (the discrete projection onto
    the box, Ioannou & Sun Sec. 8.5); unchanged (a copy) without a box. A new array."""
    if lower is None:
        return np.array(theta_hat, dtype=float)
    return np.minimum(np.maximum(theta_hat, lower), upper)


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
    phi, theta, psi = eta[3], eta[4], eta[5]
    R = rotation_body_to_ned(phi, theta, psi)
    T = euler_rate_matrix(phi, theta)  # SingularityError near theta = +-90 deg
    J = np.zeros((6, 6))
    J[:3, :3] = R
    J[3:, 3:] = T
    J_inv = np.zeros((6, 6))
    J_inv[:3, :3] = R.T
    J_inv[3:, 3:] = euler_rate_matrix_inverse(phi, theta)
    eta_dot = J @ nu

    eta_r, eta_dot_r, eta_ddot_r = trajectory.evaluate(t_s)
    i = design.interval_index(t_s)
    eta_err, eta_dot_err = tracking_errors(eta_r, eta_dot_r, eta, eta_dot)
    tau_r, tau_ff = nominal_and_feedforward(design, i, eta_r, eta_dot_r, eta_ddot_r)
    s = error_signal(design, eta_err, eta_dot_err)
    tau_fb = 0.5 * settings.gamma * s

    if settings.acceleration_source == "measured" and state.nu_prev is not None:
        nu_dot = (nu - state.nu_prev) / settings.dt_s
    else:
        nu_dot = J_inv @ (eta_ddot_r - jacobian_derivative(eta, nu) @ nu)
    Y = (J @ model.mass_inv) @ regressor(nu, nu_dot)
    tau_theta = Y @ state.theta_hat  # Eq. 44
    tau_breve = tau_r + tau_ff + tau_fb + tau_theta

    xi_err = np.concatenate([eta_err, eta_dot_err])
    v1 = float(xi_err @ design.W_inv @ xi_err)
    new_state = LawState(
        theta_hat=project_theta(
            adaptation_update(state.theta_hat, Y, s, settings.adaptation_gain, settings.dt_s),
            settings.theta_lower, settings.theta_upper,
        ),
        nu_prev=nu.copy(),
    )
    terms = LawTerms(
        interval=i, eta_err=eta_err, eta_dot_err=eta_dot_err, tau_r=tau_r.copy(), tau_ff=tau_ff,
        tau_fb=tau_fb, tau_theta=tau_theta, tau_breve=tau_breve, v1=v1,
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
