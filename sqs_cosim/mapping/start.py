"""The plant's state after initialization, held to the experiment's initial state.

A mapping's [start] roles are all optional, so after initialization the master reads what the
plant reports and compares it, component by component, with the experiment's initial state
(NED position, 3-2-1 Euler angles, FRD body velocities). Two things can differ:

* a component the mapping writes (a mapped [start] role) that the outputs do not reflect:
  the FMU took the start value but publishes its outputs only after its first doStep ("late
  outputs"). The master never feeds the controller that stale state: with
  `late_outputs = "start_values"` (default) the t = 0 sample takes the written start values
  (a warning), with `late_outputs = "refuse"` the run stops with a message naming the fix.
  After the first plant step the plant must report those values (`check_first_step`), or
  it did not take them after all;
* a component the mapping does not write: the FMU starts where it starts. Beyond the
  tolerance that is an error naming the role and both values, unless
  `accept_plant_initial_state = true`: a warning, and the run starts from what the plant
  reports (recorded in summary.json under "plant_start").

Pure functions on arrays; `MappedPlant` applies the result to its state.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..vehicle.kinematics import STATE_NAMES, wrap_angle
from .plant_mapping import PlantMapping

COMPONENT_UNITS = ("m",) * 3 + ("rad",) * 3 + ("m/s",) * 3 + ("rad/s",) * 3
_ANGLES = (3, 4, 5)
# The role that writes each component when the mapping has none for it.
_UNMAPPED_ROLE = ("start.position",) * 3 + ("start.euler",) * 2 + ("start.heading",) \
    + ("start.linear_velocity",) * 3 + ("start.angular_velocity",) * 3
_SHOWN = 3  # differences spelled out in one message; the rest counted


def start_coverage(mapping: PlantMapping) -> tuple[str | None, ...]:
    """The mapped [start] role that writes each of the 12 state components (None: unmapped)."""
    roles: list[str | None] = [None] * 12
    for role, components in (("position", range(0, 3)), ("euler", range(3, 6)), ("quaternion", range(3, 6)),
                             ("heading", (5,)), ("linear_velocity", range(6, 9)),
                             ("angular_velocity", range(9, 12))):
        if role in mapping.start:
            for i in components:
                roles[i] = f"start.{role}"
    return tuple(roles)


@dataclasses.dataclass(frozen=True)
class Difference:
    """One state component on which the plant and the experiment (or the written start value) differ."""

    role: str
    index: int
    plant: float
    experiment: float
    mapped: bool

    @property
    def component(self) -> str:
        return STATE_NAMES[self.index]

    @property
    def unit(self) -> str:
        return COMPONENT_UNITS[self.index]

    def text(self) -> str:
        if self.mapped:  # the value written as a start value, missed by the outputs
            return (f"{self.role} ({self.component}): written {self.experiment:.9g} {self.unit}, "
                    f"the outputs read {self.plant:.9g} {self.unit}")
        return (f"{self.role} ({self.component}, unmapped): the plant reports {self.plant:.9g} {self.unit}, "
                f"the experiment starts at {self.experiment:.9g} {self.unit}")

    def as_dict(self) -> dict[str, Any]:
        return {"role": self.role, "component": self.component, "unit": self.unit, "plant": self.plant,
                "experiment": self.experiment, "mapped": self.mapped}


def _listed(differences: list[Difference]) -> str:
    shown = "; ".join(d.text() for d in differences[:_SHOWN])
    return shown + (f" ({len(differences) - _SHOWN} more)" if len(differences) > _SHOWN else "")


def _gap(i: int, a: float, b: float) -> float:
    return abs(float(wrap_angle(a - b))) if i in _ANGLES else abs(a - b)


@dataclasses.dataclass(frozen=True)
class InitialState:
    """The state the run starts from (the t = 0 sample) and how it was settled."""

    eta: np.ndarray
    nu: np.ndarray
    source: str  # "experiment": the plant agrees with it; "plant": the plant's own state, accepted
    late_outputs: tuple[Difference, ...]  # mapped components the outputs missed after initialization
    differences: tuple[Difference, ...]   # unmapped components beyond the tolerance (accepted)
    unmapped_roles: tuple[str, ...]
    tolerance: float
    experiment_eta: np.ndarray
    experiment_nu: np.ndarray
    warnings: tuple[str, ...] = ()

    def summary(self) -> dict[str, Any]:
        """summary.json's "plant_start"."""
        return {
            "initial_state": self.source,
            "late_outputs": bool(self.late_outputs),
            "unmapped_roles": list(self.unmapped_roles),
            "tolerance": self.tolerance,
            "eta0": self.eta.tolist(),
            "nu0": self.nu.tolist(),
            "experiment_eta0": self.experiment_eta.tolist(),
            "experiment_nu0": self.experiment_nu.tolist(),
            "differences": [d.as_dict() for d in self.differences],
        }


def settle_initial_state(mapping: PlantMapping, eta0: np.ndarray, nu0: np.ndarray, eta_plant: np.ndarray,
                         nu_plant: np.ndarray, plant_name: str) -> InitialState:
    """The t = 0 state of a plant that reported (eta_plant, nu_plant) after its initialization
    with the start values of (eta0, nu0); ConfigError where the mapping's [start] policy says
    the run must not start (see the module's docstring)."""
    policy = mapping.start_policy
    tolerance = policy.tolerance
    experiment = np.concatenate([np.asarray(eta0, dtype=float), np.asarray(nu0, dtype=float)])
    reported = np.concatenate([np.asarray(eta_plant, dtype=float), np.asarray(nu_plant, dtype=float)])
    coverage = start_coverage(mapping)
    where = f"mapping {mapping.origin}"
    warnings: list[str] = []

    state = reported.copy()
    late = [Difference(role, i, float(reported[i]), float(experiment[i]), True)
            for i, role in enumerate(coverage)
            if role is not None and _gap(i, reported[i], experiment[i]) > tolerance]
    if late:
        unmapped = mapping.unmapped_start_roles()
        what = (f"{plant_name}: its outputs after initialization do not reflect the start values written "
                f"({_listed(late)}): the FMU publishes its outputs only after its first step")
        if policy.late_outputs == "refuse":
            raise ConfigError(f"{what}; set [start] late_outputs = \"start_values\" in {where} to take the "
                              "written start values for t = 0, or have the FMU compute its outputs in "
                              "exitInitializationMode")
        for i, role in enumerate(coverage):
            if role is not None:
                state[i] = experiment[i]
        warnings.append(f"{what}; the t = 0 sample takes the written start values"
                        + (f", and for what the mapping does not write ({', '.join(unmapped)}) what the FMU "
                           "reports after initialization" if unmapped else ""))

    differences = [Difference(_UNMAPPED_ROLE[i], i, float(state[i]), float(experiment[i]), False)
                   for i, role in enumerate(coverage)
                   if role is None and _gap(i, state[i], experiment[i]) > tolerance]
    source = "experiment"
    if differences:
        what = (f"{plant_name} starts away from the experiment's initial state (tolerance {tolerance:g}): "
                f"{_listed(differences)}")
        if not policy.accept_plant_initial_state:
            roles = sorted({d.role.split(" ")[0] for d in differences})
            error = ConfigError(f"{what}; map {' and '.join(roles)} in [start] of {where}, or set "
                                "[start] accept_plant_initial_state = true to start from the plant's state")
            error.warnings = tuple(warnings)  # what was found before it (`fmu check` lists them)
            raise error
        warnings.append(f"{what}; the run starts from the plant's state (accept_plant_initial_state)")
        source = "plant"
    return InitialState(eta=state[:6].copy(), nu=state[6:].copy(), source=source, late_outputs=tuple(late),
                        differences=tuple(differences), unmapped_roles=tuple(mapping.unmapped_start_roles()),
                        tolerance=tolerance, experiment_eta=experiment[:6].copy(),
                        experiment_nu=experiment[6:].copy(), warnings=tuple(warnings))


def check_first_step(initial: InitialState, eta: np.ndarray, nu: np.ndarray, plant_name: str) -> str | None:
    """After the first plant step of a plant with late outputs: None when every component the
    outputs missed at t = 0 now reports (close to) its written start value, else the problem.
    Close: within half the gap seen after initialization (and never tighter than 10 x the
    tolerance), which one step of motion stays well within while an ignored start value does not."""
    state = np.concatenate([np.asarray(eta, dtype=float), np.asarray(nu, dtype=float)])
    for d in initial.late_outputs:
        bound = max(10.0 * initial.tolerance, 0.5 * _gap(d.index, d.plant, d.experiment))
        if not _gap(d.index, state[d.index], d.experiment) <= bound or not math.isfinite(state[d.index]):
            return (f"{plant_name} does not take {d.role} ({d.component}): written {d.experiment:.9g} {d.unit}, "
                    f"it reports {d.plant:.9g} after initialization and {state[d.index]:.9g} after its first "
                    "step; check that the mapped variable is the start value of that output")
    return None
