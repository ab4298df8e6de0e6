"""Vehicle parameters: a frozen dataclass (loaded from a TOML file by `vehicle_file`).

The default file (`sqs_cosim/data/vehicles/bluerov2_heavy.toml`) holds the BlueROV2 Heavy
values of C.-J. Wu (2018); another vehicle is another TOML file with the same keys.
Hydrodynamic derivatives keep Fossen's signs (negative), so M_A = -diag(added_mass) and
D_lin = -diag(linear_damping) are positive definite.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

ADDED_MASS_KEYS = ("X_udot", "Y_vdot", "Z_wdot", "K_pdot", "M_qdot", "N_rdot")
LINEAR_DAMPING_KEYS = ("X_u", "Y_v", "Z_w", "K_p", "M_q", "N_r")
QUADRATIC_DAMPING_KEYS = ("X_uu", "Y_vv", "Z_ww", "K_pp", "M_qq", "N_rr")
N_THRUSTER_SLOTS = 8


def frozen_array(values: Any, shape: tuple[int, ...]) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    assert array.shape == shape
    return array


@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of one vehicle (SI units, body FRD about the CO).

    Attributes:
        name, source: what the vehicle is and where its numbers come from.
        mass_kg: rigid-body mass m.
        weight_n, buoyancy_n: W and B; kept as given (not recomputed from m g).
        r_g_m, r_b_m: centres of gravity and buoyancy from the CO.
        inertia_kg_m2: principal moments of inertia [I_x, I_y, I_z] about the CO.
        added_mass: [X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot] (negative).
        linear_damping: [X_u, Y_v, Z_w, K_p, M_q, N_r] (negative).
        quadratic_damping: [X_u|u|, Y_v|v|, Z_w|w|, K_p|p|, M_q|q|, N_r|r|] (negative).
        omega_max_rad_s, c_th_n_s2: thrust curve F = c_th Omega|Omega|, Omega = cmd omega_max.
        configuration: 6 x 8 thruster configuration matrix (rows X, Y, Z, K, M, N).
        layouts: named sets of installed thrusters (1-based numbers).
        ardusub: how ArduSub drives the thrusters ([ardusub]; None without one).
    """

    name: str
    source: str
    mass_kg: float
    weight_n: float
    buoyancy_n: float
    r_g_m: np.ndarray
    r_b_m: np.ndarray
    inertia_kg_m2: np.ndarray
    added_mass: np.ndarray
    linear_damping: np.ndarray
    quadratic_damping: np.ndarray
    omega_max_rad_s: float
    c_th_n_s2: float
    configuration: np.ndarray
    layouts: dict[str, tuple[int, ...]]
    ardusub: "ArduSubMotors | None" = None

    @property
    def max_thrust_n(self) -> float:
        """Thrust of one thruster at full command, c_th omega_max^2."""
        return self.c_th_n_s2 * self.omega_max_rad_s**2

    def scaled(self, added_mass_factor: float, damping_factor: float) -> "VehicleParams":
        """The same vehicle with added mass and damping scaled (a controller's nominal model)."""
        return dataclasses.replace(
            self,
            added_mass=frozen_array(self.added_mass * added_mass_factor, (6,)),
            linear_damping=frozen_array(self.linear_damping * damping_factor, (6,)),
            quadratic_damping=frozen_array(self.quadratic_damping * damping_factor, (6,)),
        )


@dataclasses.dataclass(frozen=True)
class ArduSubMotors:
    """ArduSub's motors on this vehicle (the vehicle file's [ardusub] table).

    frame_config: ArduSub's FRAME_CONFIG (2 = vectored 6DOF, the Heavy's frame).
    motor_thruster[n - 1]: the thruster (1-based, a column of the configuration matrix) that
        ArduSub's motor n (SERVO n output) drives: the one that sits where ArduSub's factor
        table puts motor n.
    motor_direction[n - 1]: MOT_n_DIRECTION (+1 or -1) that makes that thruster push the way
        ArduSub's factor table expects of motor n (the vehicle's setup, as a BlueROV2's
        parameter file sets it).
    """

    frame_config: int
    motor_thruster: tuple[int, ...]
    motor_direction: tuple[int, ...]
