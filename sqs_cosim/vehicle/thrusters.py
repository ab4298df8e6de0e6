"""Thrusters: configuration matrix per layout, the static thrust curve and its inverse,
and the allocation of a body wrench to thrusts.

Thrust curve (the paper's static model): F = c_th Omega |Omega|, Omega = command omega_max,
so F = F_max command |command| with F_max = c_th omega_max^2.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .params import N_THRUSTER_SLOTS, VehicleParams


def layout_numbers(params: VehicleParams, layout: str) -> tuple[int, ...]:
    """The installed thrusters (1-based) of a named layout."""
    try:
        return params.layouts[layout]
    except KeyError:
        raise ConfigError(
            f"unknown thruster layout '{layout}'; this vehicle has: {', '.join(params.layouts)}"
        ) from None


def installed_mask(params: VehicleParams, layout: str) -> np.ndarray:
    """Boolean array of the 8 thruster slots: True where the layout installs a thruster."""
    mask = np.zeros(N_THRUSTER_SLOTS, dtype=bool)
    mask[[n - 1 for n in layout_numbers(params, layout)]] = True
    return mask


def configuration_matrix(params: VehicleParams, layout: str) -> np.ndarray:
    """6 x n matrix T of the layout's installed thrusters: tau = T f."""
    return params.configuration[:, [n - 1 for n in layout_numbers(params, layout)]].copy()


def thrust_from_command(params: VehicleParams, command: np.ndarray) -> np.ndarray:
    """F = c_th Omega |Omega| with Omega = clip(command, -1, 1) omega_max."""
    omega = np.clip(command, -1.0, 1.0) * params.omega_max_rad_s
    return params.c_th_n_s2 * omega * np.abs(omega)


def command_from_thrust(params: VehicleParams, thrust_n: np.ndarray) -> np.ndarray:
    """Inverse of the thrust curve: command = sign(F) sqrt(|F| / F_max), not yet saturated."""
    thrust_n = np.asarray(thrust_n, dtype=float)
    return np.sign(thrust_n) * np.sqrt(np.abs(thrust_n) / params.max_thrust_n)


def allocation_matrix(params: VehicleParams, layout: str) -> np.ndarray:
    """n x 6 map from wrench to thrusts: T^-1 for a square T, else the minimum-norm T^+."""
    T = configuration_matrix(params, layout)
    if T.shape[1] == 6:
        return np.linalg.inv(T)
    return np.linalg.pinv(T)
