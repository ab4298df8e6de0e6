"""One tracking run of an experiment: the plant FMU, the SQS-adaptive controller, the master,
and what it leaves in the results folder (result.csv, summary.json, design.npz, plots)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .controller.controller import SqsAdaptiveController, controller_from_config, nominal_params
from .controller.design import Design, design_controller
from .cosim.execution import InProcessController, Outcome, run_execution
from .cosim.manipulators import make_manipulators
from .cosim.mapped_plant import MappedPlant, mapping_problem
from .cosim.mapping import PlantMapping, builtin_mapping
from .cosim.mapping_check import check_mapping
from .cosim.observers import ProgressObserver, TrackingRecorder
from .cosim.pacing import RealTimePacer
from .cosim.plant import FmuPlant
from .cosim.signals import stop_on_sigterm
from .cosim.summary import write_summary
from .cosim.timebase import Timebase
from .errors import ConfigError, FmuError
from .experiment import Experiment
from .plant.build import ensure_plant_fmu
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


def make_plant(experiment: Experiment, fmu_path: Path, mapping: PlantMapping | None = None,
               checked: bool = False):
    """The plant slave: our FMU on the fast path (`FmuPlant`, built-in mapping), any other
    through its mapping (`MappedPlant`). `checked`: hold a user-given FMU to the built-in
    mapping first, so a foreign FMU without a mapping fails with the variable it lacks."""
    eta0, nu0 = initial_state(experiment)
    vehicle = experiment.vehicle()
    if mapping is None or mapping.builtin:
        if checked:
            md, _ = preflight(fmu_path)
            problems = check_mapping(md, builtin_mapping())
            if problems:
                raise mapping_problem(builtin_mapping(), problems, Path(fmu_path))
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


def make_controller(experiment: Experiment, design: Design) -> SqsAdaptiveController:
    config = experiment.controller
    nominal = nominal_params(config, experiment.vehicle())
    if not design.matches(nominal) or design.trajectory_spec != experiment.trajectory().spec():
        raise ConfigError("the design file was made for another experiment (nominal model or "
                          "trajectory differ); run 'sqs-cosim design' with this experiment")
    return controller_from_config(config, design, nominal, experiment.trajectory())


def base_summary(experiment: Experiment, design: Design, mode: str) -> dict[str, Any]:
    config = experiment.controller
    return {
        "mode": mode,
        "complete": False,
        "reason": "running",
        "experiment": experiment.name,
        "experiment_file": experiment.origin,
        "fmi_version": experiment.fmi_version,
        "layout": config.layout,
        "gamma": design.gamma,
        "gamma_i_min": float(design.gamma_i.min()),
        "gamma_i_max": float(design.gamma_i.max()),
        "Gamma": config.adaptation_gain,
        "nominal_added_mass_factor": config.nominal_added_mass_factor,
        "nominal_damping_factor": config.nominal_damping_factor,
        "initial_error_eta": experiment.initial_error,
        "trajectory": experiment.trajectory_spec,
        "controller_period_s": config.dt_s,
        "plant_step_s": experiment.plant_step_s,
        "duration_s": experiment.duration_s,
    }


def outcome_summary(outcome: Outcome) -> dict[str, Any]:
    paced = {} if outcome.overruns is None else {
        "overruns": outcome.overruns, "max_lateness_ms": outcome.max_lateness_s * 1e3}
    return paced | {
        "complete": outcome.complete,
        "reason": outcome.reason if not outcome.complete else "",
        "steps": outcome.controller_steps,
        "plant_steps": outcome.plant_steps,
        "sim_time_s": outcome.sim_time_s,
        "wall_time_s": outcome.wall_time_s,
        "real_time_factor": outcome.real_time_factor,
    }


def run_in_process(experiment: Experiment, out_dir: Path, design: Design | None = None,
                   plots: bool = True, progress: bool = True, *, fmu_path: Path | None = None,
                   mapping: PlantMapping | None = None, pacer: RealTimePacer | None = None) -> dict[str, Any]:
    """Run the experiment with the controller in this process; return the summary.

    `fmu_path` and `mapping` swap in another plant FMU (default: our FMU of the experiment's
    FMI version, built-in mapping); `pacer` paces the run to wall time."""
    timebase = Timebase.from_seconds(experiment.plant_step_s, experiment.controller.dt_s)
    plant_steps = timebase.steps_for(experiment.duration_s)
    user_fmu = fmu_path is not None
    fmu_path = Path(fmu_path) if user_fmu else ensure_plant_fmu(experiment.fmi_version)
    plant = make_plant(experiment, fmu_path, mapping, checked=user_fmu)  # a bad FMU fails before any file
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        design = design if design is not None else make_design(experiment)
        controller = make_controller(experiment, design)
        design.save(out_dir / "design.npz")
    except BaseException:
        plant.close()
        raise

    summary = base_summary(experiment, design, "in-process")
    summary["fmu"] = str(fmu_path)
    summary["mapping"] = mapping.origin if mapping is not None else "built-in"
    summary["manipulators"] = list(experiment.manipulators)
    if pacer is not None:
        summary["realtime_factor"] = pacer.factor
    summary_path = out_dir / "summary.json"
    write_summary(summary_path, summary)  # complete: false until the run says otherwise
    recorder = TrackingRecorder(out_dir / "result.csv", experiment.trajectory())
    observers = [recorder] + ([ProgressObserver(plant_steps // timebase.decimation)] if progress else [])
    with stop_on_sigterm(), plant:
        outcome = run_execution(plant, InProcessController(controller), timebase, plant_steps, observers,
                                pacer=pacer, manipulators=make_manipulators(experiment.manipulators))
        try:
            summary["clamped_steps"] = plant.slave.get_value("clamped_steps")
        except FmuError:  # an FMU in its error state may refuse even this read
            summary["clamped_steps"] = None
    summary.update(outcome_summary(outcome))
    summary.update(recorder.metrics())
    summary["theta_hat_final"] = controller.theta_hat
    write_summary(summary_path, summary)
    if plots:
        from .plots import plot_run

        plot_run(out_dir / "result.csv", out_dir, title=f"{experiment.name}: in-process")
    return summary
