"""The controller's state-space form of the vehicle (paper, Sec. 2).

State xi = [eta; eta_dot] (12), input tau_breve = J(eta) M0^-1 tau (acceleration units):

    xi_dot = A(xi) + B tau_breve,  A(xi) = [eta_dot; A2(xi)],  B = [0; I6],

with A2(xi) = eta_ddot without control, from Fossen's M0 nu_dot + n0(eta, nu) = tau,
eta_dot = J nu, eta_ddot = J nu_dot + J_dot nu:

    A2(xi) = J_dot(eta, nu) nu - J(eta) M0^-1 n0(eta, nu),  nu = J(eta)^-1 eta_dot.

M0, n0 are the controller's *nominal* model (a `VehicleParams`, typically the true one with
added mass and damping scaled). No ocean current: the controller does not know it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..vehicle import dynamics
from ..vehicle.kinematics import jacobian, jacobian_derivative, jacobian_inverse
from ..vehicle.params import VehicleParams


@dataclasses.dataclass(frozen=True)
class NominalModel:
    """The nominal model's constant matrices, computed once (M0, M0^-1, M_RB, M_A0)."""

    params: VehicleParams
    mass: np.ndarray
    mass_inv: np.ndarray
    rigid_body_mass: np.ndarray
    added_mass: np.ndarray

    @classmethod
    def from_params(cls, params: VehicleParams) -> "NominalModel":
        M = dynamics.mass_matrix(params)
        arrays = {
            "mass": M,
            "mass_inv": np.linalg.inv(M),
            "rigid_body_mass": dynamics.rigid_body_mass(params),
            "added_mass": dynamics.added_mass(params),
        }
        for value in arrays.values():
            value.setflags(write=False)
        return cls(params=params, **arrays)


def split(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(eta, eta_dot) of xi."""
    return xi[:6], xi[6:]


def xi_from_state(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """xi = [eta; J(eta) nu]."""
    return np.concatenate([eta, jacobian(eta) @ nu])


def unforced_acceleration(model: NominalModel, xi: np.ndarray) -> np.ndarray:
    """A2(xi): eta_ddot of the nominal model with tau = 0."""
    eta, eta_dot = split(xi)
    nu = jacobian_inverse(eta) @ eta_dot
    n0 = dynamics.hydro_forces(model.params, eta, nu)
    return jacobian_derivative(eta, nu) @ nu - jacobian(eta) @ (model.mass_inv @ n0)


def input_gain(model: NominalModel, eta: np.ndarray) -> np.ndarray:
    """J(eta) M0^-1: tau_breve = J M0^-1 tau."""
    return jacobian(eta) @ model.mass_inv


def state_derivative(model: NominalModel, xi: np.ndarray, tau_breve: np.ndarray) -> np.ndarray:
    """xi_dot = A(xi) + B tau_breve (the nominal model in the controller's coordinates)."""
    return np.concatenate([xi[6:], unforced_acceleration(model, xi) + tau_breve])
