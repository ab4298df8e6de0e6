"""The parts of a tracking run, built from an experiment: the initial state, the plant slave
(our FMU or a mapped third-party one), the offline design and the controller. Every mode
builds them here, so an experiment means the same thing in every mode."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .controller.adaptive_controller import SqsAdaptiveController, controller_from_config, nominal_params
from .controller.offline_design import Design, design_controller
from .cosim.fmu_plant import FmuPlant
from .cosim.mapped_plant import MappedPlant, mapping_problem
from .cosim.mapping import PlantMapping, builtin_mapping
from .cosim.mapping_check import check_mapping
from .errors import ConfigError
from .experiment import Experiment
from .plant.fmu_file import preflight
from .plant.variables import STATE_NAMES, plant_variables
from .vehicle.kinematics import jacobian_inverse
from .vehicle.params import VehicleParams
from .vehicle.thrusters import installed_mask


def initial_state(experiment: Experiment) -> tuple[np.ndarray, np.ndarray]:
    """eta0 = eta_ref(0) - initial_error; nu0 gives the reference's eta_dot at eta0."""
    eta_ref, eta_dot_ref, _ = experiment.trajectory().evaluate(0.0)
    eta0 = eta_ref - experiment.initial_error
    return eta0, jacobian_inverse(eta0) @ eta_dot_ref


def plant_start_values(vehicle: VehicleParams, layout: str, eta0: np.ndarray, nu0: np.ndarray) -> dict[str, Any]:
    """FMU parameters: the experiment's vehicle (so any vehicle file drives our FMU), the
    installed thrusters of the layout, and the initial state."""
    values: dict[str, Any] = {
        v.name: v.start for v in plant_variables(vehicle) if v.causality == "parameter"
    }
    for k, installed in enumerate(installed_mask(vehicle, layout), start=1):
        values[f"thruster_installed_{k}"] = bool(installed)
    for name, value in zip(STATE_NAMES, np.concatenate([eta0, nu0])):
        values[f"{name}0"] = float(value)
    return values


def check_plant(fmu_path: Path, mapping: PlantMapping | None = None) -> None:
    """A one-line error (ConfigError, FmuError) unless the FMU at fmu_path, read through
    `mapping` (default: the built-in mapping of our FMU), can be the experiment's plant. It
    reads the FMU's description only: cheap enough to run before any process starts."""
    chosen = mapping if mapping is not None else builtin_mapping()
    if not chosen.builtin:
        chosen.require_complete()
    md, _ = preflight(fmu_path)
    problems = check_mapping(md, chosen)
    if problems:
        raise mapping_problem(chosen, problems, Path(fmu_path))


def make_plant(experiment: Experiment, fmu_path: Path, mapping: PlantMapping | None = None,
               checked: bool = False):
    """The plant slave: our FMU on the fast path (`FmuPlant`, built-in mapping), any other
    through its mapping (`MappedPlant`). `checked`: hold a user-given FMU to its mapping first
    (`check_plant`), so a foreign FMU without a mapping fails with the variable it lacks."""
    if checked:
        check_plant(fmu_path, mapping)
    eta0, nu0 = initial_state(experiment)
    vehicle = experiment.vehicle()
    if mapping is None or mapping.builtin:
        return FmuPlant(fmu_path, plant_start_values(vehicle, experiment.controller.layout, eta0, nu0))
    mapping.require_complete()
    return MappedPlant(fmu_path, mapping, vehicle, eta0, nu0)


def make_design(experiment: Experiment) -> Design:
    """The offline design (Sec. 2-3) for the experiment's trajectory and nominal model."""
    config = experiment.controller
    return design_controller(
        experiment.trajectory(), nominal_params(config, experiment.vehicle()),
        experiment.duration_s, config.spacing_s, config.gamma_margin, config.choices(),
    )


def check_design(experiment: Experiment, design: Design) -> None:
    """A ConfigError unless `design` was made for this experiment's nominal model and trajectory."""
    nominal = nominal_params(experiment.controller, experiment.vehicle())
    if not design.matches(nominal) or design.trajectory_spec != experiment.trajectory().spec():
        raise ConfigError("the design file was made for another experiment (nominal model or "
                          "trajectory differ); run 'sqs-cosim design' with this experiment")


def make_controller(experiment: Experiment, design: Design) -> SqsAdaptiveController:
    check_design(experiment, design)
    config = experiment.controller
    return controller_from_config(config, design, nominal_params(config, experiment.vehicle()),
                                  experiment.trajectory())
