"""`SqsAdaptiveController`: the stateful object around the pure law (no I/O, deterministic).

    ctrl = SqsAdaptiveController(design, nominal_params, layout="six",
                                 adaptation_gain=2e3, dt_s=0.01)
    out = ctrl.step(t_s, eta, nu)      # eta with psi wrapped or not; nu body velocities
    out.commands                        # 8 thruster commands in [-1, 1], 0 where uninstalled

`build_controller(config, vehicle, trajectory, duration_s)` makes the nominal model from the
true vehicle and the config's factors, runs the offline design and builds the controller;
`controller_from_config(config, design, nominal, trajectory)` builds it for a given design.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import ConfigError
from ..trajectory import Trajectory, trajectory_from_spec
from ..vehicle.params import VehicleParams
from ..vehicle.thrusters import allocation_matrix, installed_mask
from .config import ControllerConfig
from .offline_design import Design, design_controller
from .law import LawSettings, LawState, actuate, law_step
from .fast import (
    OUT_COMMANDS, OUT_ETA_DOT_ERR, OUT_ETA_ERR, OUT_INTERVAL, OUT_N_SATURATED, OUT_TAU_BODY,
    OUT_TAU_BREVE, OUT_TAU_FB, OUT_TAU_FF, OUT_TAU_R, OUT_TAU_THETA, OUT_THETA_USED, OUT_THRUST,
    OUT_V1, FastLaw,
)
from .model import NominalModel
from .regressor import N_THETA, theta_box


@dataclasses.dataclass(frozen=True)
class ControllerOutput:
    """One controller step.

    commands, thrust_n: 8 slots (zeros for uninstalled thrusters); thrust_n is what the
    saturated commands produce. tau_body: the requested body wrench (N, N m).
    tau_r, tau_ff, tau_fb, tau_theta, tau_breve: the law's terms in acceleration units
    (tau_breve = J M0^-1 tau). theta_hat: the estimate used in this step's tau_theta.
    v1 = xi_err^T W^-1 xi_err. n_saturated: commands clipped to [-1, 1].
    """

    t_s: float
    interval: int
    commands: np.ndarray
    thrust_n: np.ndarray
    tau_body: np.ndarray
    tau_r: np.ndarray
    tau_ff: np.ndarray
    tau_fb: np.ndarray
    tau_theta: np.ndarray
    tau_breve: np.ndarray
    theta_hat: np.ndarray
    eta_err: np.ndarray
    eta_dot_err: np.ndarray
    v1: float
    n_saturated: int

    @property
    def saturated(self) -> bool:
        return self.n_saturated > 0


class SqsAdaptiveController:
    """The SQS-adaptive tracking controller (Kumar, Dasgupta & Kumar 2008).

    design: the offline `Design` (made for `nominal`); nominal: the controller's nominal
    vehicle model; trajectory: the reference (default: rebuilt from the design's spec; if
    given, its spec must equal the design's); layout: installed thrusters; adaptation_gain:
    Gamma (scalar or 18 values); dt_s: the controller period used to integrate Theta_hat;
    theta_hat0: the initial estimate (default 0, the nominal model; inside the box below).

    Two additions of ours, not in the paper, for the case its analysis leaves out: thrusters
    that saturate, so that the wrench asked for is not delivered, the tracking error stays
    large and the update (proportional to it) winds Theta_hat up.

    theta_bound_factor (default 3.0; None or inf: off): parameter projection (Ioannou & Sun,
    "Robust Adaptive Control", Sec. 8.5). Theta_hat is kept in the box of `regressor.theta_box`:
    every true derivative has the nominal one's sign and at most theta_bound_factor times its
    magnitude. The update is clipped to the box componentwise after each Euler step (the
    discrete projection for a box and diagonal Gamma), which keeps the Lyapunov argument and
    bounds Theta_hat whatever happens. Needs theta_bound_factor >= 1 / (nominal factor) for
    the true Theta to be inside (2 for the 50 % model).

    freeze_adaptation_on_saturation (default True): in a step where any thruster command
    saturates, Theta_hat is not updated (conditional integration). Helix, 50 % model, six
    40 N thrusters, errors of +-(0.5 m, 0.1-0.2 rad), Gamma = 2e3 and 5e3, 60 s: without
    projection the loop diverges without the freeze in every case and, with it, still settles
    in saturation from some initial errors (up to 147 mm, 0.74 rad); with projection it ends
    within 0.2-1.3 mm with or without the freeze, neither consistently better (the freeze is
    kept as a second line of defence, e.g. for runs with projection off).

    `step` evaluates the law with `fast.FastLaw` (in C, precomputed constants);
    `step_reference` does the same step with the pure functions of `law`, the readable
    statement of the law. They agree to rounding and share the state.
    """

    def __init__(
        self,
        design: Design,
        nominal: VehicleParams,
        layout: str = "heavy8",
        adaptation_gain: float | np.ndarray = 0.0,
        dt_s: float = 0.01,
        trajectory: Trajectory | None = None,
        acceleration_source: str = "reference",
        theta_hat0: np.ndarray | None = None,
        freeze_adaptation_on_saturation: bool = True,
        theta_bound_factor: float | None = 3.0,
    ) -> None:
        if not design.matches(nominal):
            raise ConfigError(
                "controller: the design was made for another nominal model (its added mass or "
                "damping differ from the nominal parameters given)"
            )
        if trajectory is None:
            trajectory = trajectory_from_spec(design.trajectory_spec)
        elif trajectory.spec() != design.trajectory_spec:
            raise ConfigError("controller: the trajectory is not the one the design was made for")
        self.design = design
        self.nominal = nominal
        self.model = NominalModel.from_params(nominal)
        self.trajectory = trajectory
        self.layout = layout
        if theta_bound_factor is None or theta_bound_factor == math.inf:
            lower = upper = None
        else:
            try:
                lower, upper = theta_box(nominal, theta_bound_factor)
            except (TypeError, ValueError):
                raise ConfigError(
                    f"controller: 'theta_bound_factor' must be a number >= 1 (or None / inf for "
                    f"no projection), got {theta_bound_factor!r}"
                ) from None
        self.theta_bound_factor = theta_bound_factor
        self.settings = LawSettings(
            gamma=design.gamma, adaptation_gain=adaptation_gain, dt_s=dt_s,
            acceleration_source=acceleration_source, theta_lower=lower, theta_upper=upper,
        )
        self._allocation = allocation_matrix(nominal, layout)
        self._installed = installed_mask(nominal, layout)
        initial = LawState.initial(theta_hat0)
        if lower is not None and (np.any(initial.theta_hat < lower)
                                  or np.any(initial.theta_hat > upper)):
            raise ConfigError(
                "controller: theta_hat0 is outside the box of 'theta_bound_factor' (see "
                "regressor.theta_box)"
            )
        self._theta_hat0 = initial.theta_hat.copy()
        self.freeze_adaptation_on_saturation = bool(freeze_adaptation_on_saturation)
        self._fast = FastLaw(design, self.model, nominal, self.settings, self._allocation,
                             self._installed, self.freeze_adaptation_on_saturation)
        self.reset()

    @property
    def theta_box(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(lower, upper) of the projection, or None without projection."""
        if not self.settings.projects:
            return None
        return self.settings.theta_lower.copy(), self.settings.theta_upper.copy()

    def reset(self) -> None:
        """Back to the initial estimate (and no last nu)."""
        self._fast.set_state(self._theta_hat0, None)

    @property
    def state(self) -> LawState:
        """The law's state (theta_hat, nu_prev) as a `LawState` (a snapshot)."""
        nu_prev = self._fast.nu_prev
        return LawState(theta_hat=np.array(self._fast.theta_hat),
                        nu_prev=None if nu_prev is None else np.array(nu_prev))

    @state.setter
    def state(self, value: LawState) -> None:
        theta = np.asarray(value.theta_hat, dtype=float)
        if theta.shape != (N_THETA,):
            raise ConfigError(f"controller: theta_hat must have {N_THETA} values")
        nu_prev = None if value.nu_prev is None else np.asarray(value.nu_prev, float)
        if nu_prev is not None and nu_prev.shape != (6,):
            raise ConfigError("controller: nu_prev must have 6 values")
        self._fast.set_state(theta, nu_prev)

    @property
    def theta_hat(self) -> np.ndarray:
        return np.array(self._fast.theta_hat)

    def step(self, t_s: float, eta: np.ndarray, nu: np.ndarray) -> ControllerOutput:
        """Thruster commands for the state (eta, nu) measured at time t_s."""
        if len(eta) != 6 or len(nu) != 6:
            raise ConfigError("controller: eta and nu must have 6 values each")
        out = self._fast.step(t_s, eta, nu, self.trajectory)
        # Views of one fresh vector: each output owns its numbers, at one allocation a step.
        return ControllerOutput(
            float(t_s), int(out[OUT_INTERVAL]), out[OUT_COMMANDS:OUT_THRUST],
            out[OUT_THRUST:OUT_THETA_USED], out[OUT_TAU_BODY:OUT_COMMANDS],
            out[OUT_TAU_R:OUT_TAU_FF], out[OUT_TAU_FF:OUT_TAU_FB], out[OUT_TAU_FB:OUT_TAU_THETA],
            out[OUT_TAU_THETA:OUT_TAU_BREVE], out[OUT_TAU_BREVE:OUT_TAU_BODY],
            out[OUT_THETA_USED:OUT_V1], out[OUT_ETA_ERR:OUT_ETA_DOT_ERR],
            out[OUT_ETA_DOT_ERR:OUT_TAU_R], float(out[OUT_V1]), int(out[OUT_N_SATURATED]),
        )

    def step_reference(self, t_s: float, eta: np.ndarray, nu: np.ndarray) -> ControllerOutput:
        """`step` by the pure functions `law.law_step` and `law.actuate` (slow, readable)."""
        state = self.state
        theta_used = state.theta_hat
        terms, new_state = law_step(
            t_s, eta, nu, state, self.design, self.model, self.trajectory, self.settings
        )
        act = actuate(self.model, self.nominal, np.asarray(eta, dtype=float), terms.tau_breve,
                      self._allocation, self._installed)
        if act.n_saturated and self.freeze_adaptation_on_saturation:
            new_state = dataclasses.replace(new_state, theta_hat=theta_used)
        self.state = new_state
        return ControllerOutput(
            t_s=float(t_s),
            interval=terms.interval,
            commands=act.commands,
            thrust_n=act.thrust_n,
            tau_body=act.tau_body,
            tau_r=terms.tau_r,
            tau_ff=terms.tau_ff,
            tau_fb=terms.tau_fb,
            tau_theta=terms.tau_theta,
            tau_breve=terms.tau_breve,
            theta_hat=theta_used.copy(),
            eta_err=terms.eta_err,
            eta_dot_err=terms.eta_dot_err,
            v1=terms.v1,
            n_saturated=act.n_saturated,
        )


def nominal_params(config: ControllerConfig, vehicle: VehicleParams) -> VehicleParams:
    """The controller's nominal model: the vehicle with the config's factors."""
    return vehicle.scaled(config.nominal_added_mass_factor, config.nominal_damping_factor)


def controller_from_config(
    config: ControllerConfig, design: Design, nominal: VehicleParams,
    trajectory: Trajectory | None = None,
) -> SqsAdaptiveController:
    """The controller for an existing design, with every setting of `config` (gain, period,
    layout, acceleration source, projection, freeze on saturation)."""
    return SqsAdaptiveController(
        design, nominal, layout=config.layout, adaptation_gain=config.gamma_vector(),
        dt_s=config.dt_s, trajectory=trajectory, acceleration_source=config.acceleration_source,
        freeze_adaptation_on_saturation=config.freeze_adaptation_on_saturation,
        theta_bound_factor=config.theta_bound_factor,
    )


def build_controller(
    config: ControllerConfig, vehicle: VehicleParams, trajectory: Trajectory, duration_s: float
) -> SqsAdaptiveController:
    """Nominal model from `vehicle` and `config`, offline design over [0, duration_s], controller."""
    nominal = nominal_params(config, vehicle)
    design = design_controller(
        trajectory, nominal, duration_s, config.spacing_s, config.gamma_margin, config.choices()
    )
    return controller_from_config(config, design, nominal, trajectory)
