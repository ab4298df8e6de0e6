"""`SqsAdaptiveController`: the stateful object around the pure law (no I/O, deterministic).

    ctrl = SqsAdaptiveController(design, nominal_params, layout="six",
                                 adaptation_gain=2e3, dt_s=0.01)
    out = ctrl.step(t_s, eta, nu)      # eta with psi wrapped or not; nu body velocities
    out.commands                        # 8 thruster commands in [-1, 1], 0 where uninstalled

`build_controller(config, vehicle, trajectory, duration_s)` makes the nominal model from the
true vehicle and the config's factors, runs the offline design and builds the controller.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ConfigError
from ..trajectory import Trajectory, trajectory_from_spec
from ..vehicle.params import VehicleParams
from ..vehicle.thrusters import allocation_matrix, installed_mask
from .config import ControllerConfig
from .design import Design, design_controller
from .law import LawSettings, LawState, actuate, law_step
from .model import NominalModel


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
    Gamma (scalar or 18 values); dt_s: the controller period used to integrate Theta_hat.

    freeze_adaptation_on_saturation (default True; our addition, not in the paper): in a step
    where any thruster command saturates, Theta_hat is not updated. The paper's analysis
    assumes the wrench is delivered; when it is not, the tracking error stays large and the
    update (proportional to it) winds Theta_hat up. In our runs (helix, 50 % model,
    Gamma = 2e3, 0.77 m initial error, six thrusters of 40 N) the loop diverged without this
    and converged with it; with forces applied directly (no saturation) it converged either way.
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
        self.settings = LawSettings(
            gamma=design.gamma, adaptation_gain=adaptation_gain, dt_s=dt_s,
            acceleration_source=acceleration_source,
        )
        self._allocation = allocation_matrix(nominal, layout)
        self._installed = installed_mask(nominal, layout)
        self._theta_hat0 = theta_hat0
        self.freeze_adaptation_on_saturation = bool(freeze_adaptation_on_saturation)
        self.state = LawState.initial(theta_hat0)

    def reset(self) -> None:
        """Back to the initial estimate."""
        self.state = LawState.initial(self._theta_hat0)

    @property
    def theta_hat(self) -> np.ndarray:
        return self.state.theta_hat.copy()

    def step(self, t_s: float, eta: np.ndarray, nu: np.ndarray) -> ControllerOutput:
        """Thruster commands for the state (eta, nu) measured at time t_s."""
        theta_used = self.state.theta_hat
        terms, new_state = law_step(
            t_s, eta, nu, self.state, self.design, self.model, self.trajectory, self.settings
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


def build_controller(
    config: ControllerConfig, vehicle: VehicleParams, trajectory: Trajectory, duration_s: float
) -> SqsAdaptiveController:
    """Nominal model from `vehicle` and `config`, offline design over [0, duration_s], controller."""
    nominal = nominal_params(config, vehicle)
    design = design_controller(
        trajectory, nominal, duration_s, config.spacing_s, config.gamma_margin, config.choices()
    )
    return SqsAdaptiveController(
        design, nominal, layout=config.layout, adaptation_gain=config.gamma_vector(),
        dt_s=config.dt_s, trajectory=trajectory, acceleration_source=config.acceleration_source,
    )
