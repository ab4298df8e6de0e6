"""The vehicle physics shared by the third-party test plants: sqs_cosim's numpy model
(`sqs_cosim.vehicle.dynamics`) under the same fixed-step RK4 as our C plant, so that a plant
built by another tool with the same physics must give our trajectory to round-off.

Shipped into each PythonFMU as a project file; it imports sqs_cosim, which the host
(this test run) has installed.
"""

from __future__ import annotations

import numpy as np

from sqs_cosim.fmu.me_slave import split_step
from sqs_cosim.vehicle.dynamics import state_derivative
from sqs_cosim.vehicle.vehicle_file import load_vehicle

INTERNAL_STEP_S = 1e-3


class VehicleRk4:
    """NED/FRD state [eta; nu], thrust per thruster in N (or the generalized force `tau`
    itself, when set), current in NED, RK4 substeps. `params`: default, the default vehicle."""

    def __init__(self, params=None) -> None:
        self.params = params if params is not None else load_vehicle()
        self.state = np.zeros(12)
        self.thrust_n = np.zeros(8)
        self.tau = None  # 6 forces and moments (N, N.m) in place of the thrusters' through the configuration
        self.current_ned = np.zeros(3)

    def _rk4(self, tau: np.ndarray, dt: float) -> None:
        f = lambda s: state_derivative(self.params, s, tau, self.current_ned)  # noqa: E731
        x = self.state
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        self.state = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def advance(self, step_s: float) -> None:
        tau = self.params.configuration @ self.thrust_n if self.tau is None else np.asarray(self.tau, dtype=float)
        h = INTERNAL_STEP_S
        n_full, rest = split_step(step_s, h)
        for _ in range(n_full):
            self._rk4(tau, h)
        if rest > 0.0:
            self._rk4(tau, rest)
