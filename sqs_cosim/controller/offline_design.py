"""The offline design along a reference trajectory (paper, Secs. 3-4).

Nominal points t_i = i * spacing_s, i = 0..N-1, cover [0, duration_s]. At each one:
xi_r(t_i) = [eta_r; eta_dot_r], the linearization (A21_i, A22_i) of the nominal model,
gamma_i (Eq. 8), and the nominal input (Eq. 20)

    tau_r(t_i) = eta_ddot_r(t_i) - A2(xi_r(t_i))   (acceleration units, tau_breve space).

gamma = margin * max_i gamma_i (see `quadratic_stabilization.choose_gamma`). A `Design` holds all of it and
round-trips exactly through an .npz file (arrays bit for bit, the trajectory as its spec).
"""

from __future__ import annotations

import dataclasses
import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..trajectory import Trajectory, check_pitch_range
from ..vehicle.params import VehicleParams
from . import quadratic_stabilization
from .config import ControllerConfig
from .linearize import linearize_analytic
from .model import NominalModel, unforced_acceleration

_FORMAT = "sqs-cosim-design-1"
# A time within this fraction of a spacing below t_i counts as t_i (float rounding of k*dt).
INTERVAL_TOLERANCE = 1e-9

_ARRAY_FIELDS = (
    "t_nominal_s", "xi_r", "eta_ddot_r", "tau_r", "A21", "A22", "gamma_i", "W", "W_inv",
    "A11", "A12", "F", "Q0", "R",
    "nominal_added_mass", "nominal_linear_damping", "nominal_quadratic_damping",
)


@dataclasses.dataclass(frozen=True, eq=False)
class Design:
    """Everything the online law needs from the offline design.

    t_nominal_s (N,), xi_r (N, 12), eta_ddot_r (N, 6), tau_r (N, 6), A21 and A22 (N, 6, 6),
    gamma_i (N,), gamma, gamma_margin, spacing_s, duration_s, W and W_inv (12, 12), the SQS
    choices (A11, A12, F, Q0, R), the nominal model's hydrodynamic parameters it was made for,
    and the trajectory's spec.
    """

    t_nominal_s: np.ndarray
    xi_r: np.ndarray
    eta_ddot_r: np.ndarray
    tau_r: np.ndarray
    A21: np.ndarray
    A22: np.ndarray
    gamma_i: np.ndarray
    gamma: float
    gamma_margin: float
    spacing_s: float
    duration_s: float
    W: np.ndarray
    W_inv: np.ndarray
    A11: np.ndarray
    A12: np.ndarray
    F: np.ndarray
    Q0: np.ndarray
    R: np.ndarray
    nominal_added_mass: np.ndarray
    nominal_linear_damping: np.ndarray
    nominal_quadratic_damping: np.ndarray
    trajectory_spec: dict[str, Any]

    @property
    def n_points(self) -> int:
        return int(self.t_nominal_s.shape[0])

    @property
    def index_of_max_gamma(self) -> int:
        """The nominal point with the largest gamma_i (the one that sets gamma)."""
        return int(np.argmax(self.gamma_i))

    @property
    def time_of_max_gamma_s(self) -> float:
        return float(self.t_nominal_s[self.index_of_max_gamma])

    @property
    def choices(self) -> quadratic_stabilization.SqsChoices:
        return quadratic_stabilization.SqsChoices(A11=self.A11, A12=self.A12, F=self.F, Q0=self.Q0, R=self.R)

    def interval_index(self, t_s: float) -> int:
        """i with t_i <= t < t_{i+1}, clipped to [0, N-1] (beyond the end: the last point)."""
        i = math.floor((t_s - float(self.t_nominal_s[0])) / self.spacing_s + INTERVAL_TOLERANCE)
        return min(max(i, 0), self.n_points - 1)

    def matches(self, nominal: VehicleParams) -> bool:
        """True if this design was made for the nominal model `nominal`."""
        return (
            np.array_equal(self.nominal_added_mass, nominal.added_mass)
            and np.array_equal(self.nominal_linear_damping, nominal.linear_damping)
            and np.array_equal(self.nominal_quadratic_damping, nominal.quadratic_damping)
        )

    def save(self, path: str | Path) -> None:
        """Write an .npz file (no pickle); `Design.load` gives back an equal design."""
        scalars = {
            "format": _FORMAT,
            "gamma": self.gamma,
            "gamma_margin": self.gamma_margin,
            "spacing_s": self.spacing_s,
            "duration_s": self.duration_s,
            "trajectory_spec": self.trajectory_spec,
        }
        arrays = {name: getattr(self, name) for name in _ARRAY_FIELDS}
        # float.hex keeps the scalars bit-exact through JSON.
        scalars_hex = {k: (v.hex() if isinstance(v, float) else v) for k, v in scalars.items()}
        with open(path, "wb") as file:
            np.savez(file, meta=np.array(json.dumps(scalars_hex)), **arrays)

    @classmethod
    def load(cls, path: str | Path) -> "Design":
        remake = "make one with 'sqs-cosim design'"
        try:
            with open(path, "rb") as file:
                is_zip = file.read(4) == b"PK\x03\x04"  # an .npz is a zip archive
        except OSError as exc:
            raise ConfigError(f"cannot read controller design {path}: {exc.strerror}") from None
        if not is_zip:
            raise ConfigError(f"{path} is not a controller design (.npz) file; {remake}")
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                arrays = {name: np.array(data[name]) for name in _ARRAY_FIELDS}
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ConfigError(f"controller design {path} is damaged or incomplete ({exc}); {remake}") from None
        if not isinstance(meta, dict) or meta.get("format") != _FORMAT:
            raise ConfigError(f"{path}: not a controller design of this sqs-cosim; {remake}")
        for value in arrays.values():
            value.setflags(write=False)
        return cls(
            gamma=float.fromhex(meta["gamma"]),
            gamma_margin=float.fromhex(meta["gamma_margin"]),
            spacing_s=float.fromhex(meta["spacing_s"]),
            duration_s=float.fromhex(meta["duration_s"]),
            trajectory_spec=meta["trajectory_spec"],
            **arrays,
        )

    def equals(self, other: "Design") -> bool:
        """Exact equality of every field (arrays bit for bit)."""
        if not isinstance(other, Design):
            return False
        for field in dataclasses.fields(self):
            a, b = getattr(self, field.name), getattr(other, field.name)
            if isinstance(a, np.ndarray):
                if a.shape != b.shape or a.dtype != b.dtype or not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True


def nominal_times(duration_s: float, spacing_s: float) -> np.ndarray:
    """t_i = i * spacing_s for i = 0 .. ceil(duration / spacing): the last covers the end
    (spacing_s: ControllerConfig's, checked there)."""
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(f"controller design: 'duration_s' must be positive, got {duration_s!r}")
    n = int(math.ceil(duration_s / spacing_s - 1e-9)) + 1
    return np.arange(n) * float(spacing_s)


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def design_controller(
    trajectory: Trajectory,
    nominal: VehicleParams,
    duration_s: float,
    config: ControllerConfig,
) -> Design:
    """The offline SQS design of the controller for `trajectory` and the nominal model over
    [0, duration_s], with the config's spacing_s, gamma_margin and SQS choices (F, Q0, R)."""
    spacing_s, gamma_margin, choices = config.spacing_s, config.gamma_margin, config.choices()
    t = nominal_times(duration_s, spacing_s)
    check_pitch_range(trajectory, float(t[0]), float(t[-1]))
    model = NominalModel.from_params(nominal)
    W = quadratic_stabilization.common_lyapunov_matrix(choices)
    n = t.shape[0]
    xi_r = np.zeros((n, 12))
    eta_ddot_r = np.zeros((n, 6))
    tau_r = np.zeros((n, 6))
    A21 = np.zeros((n, 6, 6))
    A22 = np.zeros((n, 6, 6))
    gamma_i = np.zeros(n)
    for i, ti in enumerate(t):
        eta, eta_dot, eta_ddot = trajectory.evaluate(float(ti))
        xi = np.concatenate([eta, eta_dot])
        xi_r[i] = xi
        eta_ddot_r[i] = eta_ddot
        tau_r[i] = eta_ddot - unforced_acceleration(model, xi)  # Eq. 20
        A21[i], A22[i] = linearize_analytic(model, xi)
        gamma_i[i] = quadratic_stabilization.gamma_general(A21[i], A22[i], choices, W)  # Eq. 8
    gamma = quadratic_stabilization.choose_gamma(gamma_i, gamma_margin)
    return Design(
        t_nominal_s=_frozen(t),
        xi_r=_frozen(xi_r),
        eta_ddot_r=_frozen(eta_ddot_r),
        tau_r=_frozen(tau_r),
        A21=_frozen(A21),
        A22=_frozen(A22),
        gamma_i=_frozen(gamma_i),
        gamma=float(gamma),
        gamma_margin=float(gamma_margin),
        spacing_s=float(spacing_s),
        duration_s=float(duration_s),
        W=_frozen(W),
        W_inv=_frozen(np.linalg.inv(W)),
        A11=choices.A11,
        A12=choices.A12,
        F=choices.F,
        Q0=choices.Q0,
        R=choices.R,
        nominal_added_mass=_frozen(nominal.added_mass),
        nominal_linear_damping=_frozen(nominal.linear_damping),
        nominal_quadratic_damping=_frozen(nominal.quadratic_damping),
        trajectory_spec=trajectory.spec(),
    )
