"""The parts of a tracking run, built from an experiment: the initial state, the plant slave
(our FMU or a mapped third-party one), the offline design and the controller. Every mode
builds them here, so an experiment means the same thing in every mode."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .controller.adaptive_controller import SqsAdaptiveController, nominal_params
from .controller.offline_design import Design, design_controller
from .cosim.fmu_plant import FmuPlant
from .cosim.ssp_system import SspSystem
from .cosim.state_codec import AngleUnwrapper, decode_state, encode_state
from .errors import ConfigError, FmuError
from .experiment import Experiment
from .fmu.archive import preflight
from .fmu.ssd import read_system
from .limits import LimitWatch
from .mapping.check import check_mapping
from .mapping.mapped_plant import MappedPlant, mapping_problem
from .mapping.plant_mapping import PlantMapping, builtin_mapping
from .mapping.start import settle_initial_state
from .plant.build import ensure_plant_fmu
from .plant.variables import plant_variables
from .run_plan import FMU, OURS, SSP, PlantSource
from .trajectory import PLACEMENT_KEYS, anchored_spec, trajectory_from_spec
from .vehicle.kinematics import STATE_NAMES, jacobian_inverse
from .vehicle.params import VehicleParams
from .vehicle.thrusters import installed_mask


def initial_state(experiment: Experiment) -> tuple[np.ndarray, np.ndarray]:
    """eta0 = eta_ref(0) - initial_error; nu0 gives the reference's eta_dot at eta0. With
    `anchor = "vehicle"`, eta_ref is the trajectory as written, and eta_dot that of the
    trajectory anchored at eta0 (the one the run tracks), so the same whether or not the
    anchor is resolved yet."""
    written = experiment.written_spec
    eta_ref, eta_dot_ref, _ = trajectory_from_spec(written).evaluate(0.0)
    eta0 = eta_ref - experiment.initial_error
    if experiment.anchored_or_pending:
        eta_dot_ref = trajectory_from_spec(anchored_spec(written, eta0)).eta_dot(0.0)
    return eta0, jacobian_inverse(eta0) @ eta_dot_ref


def anchor_at_start(experiment: Experiment, plant) -> Experiment:
    """`anchor = "vehicle"` resolved at the plant's t = 0 state as the link carries it (float32,
    `state_codec`), which is the first state a controller receives: both ends place the
    trajectory alike. Any other experiment as it is."""
    if not experiment.anchor_pending:
        return experiment
    eta, _ = decode_state(encode_state(0, plant.eta[:3], plant.quaternion, plant.nu), AngleUnwrapper())
    return experiment.anchored(eta)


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
    md, _ = preflight(fmu_path, validate=True)
    problems = check_mapping(md, chosen)
    if problems:
        raise mapping_problem(chosen, problems, Path(fmu_path))


def _check_system(ssp_path: Path, mapping: PlantMapping) -> None:
    """`check_plant` for an SSP system (`--ssp`), through the mapping of its connectors."""
    system = read_system(ssp_path)
    try:
        problems = check_mapping(system.model_description, mapping)
    finally:
        system.close()
    if problems:
        raise mapping_problem(mapping, problems, Path(ssp_path))


def check_plant_source(experiment: Experiment, source: PlantSource) -> None:
    """A one-line error unless a user-given plant can be the experiment's plant through its
    mapping (`check_plant`, `layout_problem`); ours needs no check. Reads descriptions only: it
    runs before any file is written or process started."""
    if source.kind == SSP:
        _check_system(source.path, source.mapping)
    elif source.kind == FMU:
        check_plant(source.path, source.mapping)
    if source.kind != OURS:
        problem = layout_problem(experiment, source.mapping)
        if problem is not None:
            raise ConfigError(problem)


def layout_problem(experiment: Experiment, mapping: PlantMapping | None) -> str | None:
    """What is wrong when the experiment's layout drives thrusters the mapping does not map:
    their commands would go nowhere, and the run would end 'complete', tracking worse."""
    if mapping is None or mapping.builtin or mapping.thrusters is None:
        return None
    layout = experiment.controller.layout
    installed = [k for k, on in enumerate(installed_mask(experiment.vehicle(), layout), start=1) if on]
    unmapped = [k for k in installed if k not in mapping.thrusters.slots]
    if not unmapped:
        return None
    return (f"the experiment's layout '{layout}' drives thruster{'s' if len(unmapped) > 1 else ''} "
            f"{', '.join(map(str, unmapped))}, which the mapping {mapping.origin} does not map (its slots: "
            f"{', '.join(map(str, mapping.thrusters.slots))}); set controller.layout to the FMU's thrusters "
            "(the vehicle file's [thrusters.layouts]) or map them")


def plant_fmu_path(source: PlantSource) -> Path | None:
    """The FMU file the plant runs: ours (built now if missing or stale), the given one, or
    None for an SSP system (its FMUs are inside it)."""
    if source.kind == OURS:
        return ensure_plant_fmu(source.fmi_version)
    return source.path if source.kind == FMU else None


def make_plant(experiment: Experiment, source: PlantSource, checked: bool = True):
    """The plant slave: our FMU on the fast path (`FmuPlant`, built-in mapping), any other
    through its mapping (`MappedPlant`), initialized, its state settled against the
    experiment's initial state (`plant.initial_state`, `mapping.start`). `checked`: hold
    a user-given plant to its mapping first (`check_plant_source`), so a foreign FMU without a
    mapping fails with the variable it lacks. An SSP system is stepped by its mapping's
    `ssp_scheme` (`cosim.ssp_system.SspSystem`)."""
    if checked:
        check_plant_source(experiment, source)
    eta0, nu0 = initial_state(experiment)
    vehicle = experiment.vehicle()
    mapping = source.mapping
    if source.kind == SSP:
        system = SspSystem(source.path, scheme=mapping.ssp_scheme, model_exchange_step_s=mapping.model_exchange_step_s)
        return MappedPlant(system, mapping, vehicle, eta0, nu0)
    fmu_path = plant_fmu_path(source)
    if mapping is None:
        plant = FmuPlant(fmu_path, plant_start_values(vehicle, experiment.controller.layout, eta0, nu0))
        try:
            plant.initial_state = settle_initial_state(builtin_mapping(), eta0, nu0, plant.eta, plant.nu,
                                                       Path(fmu_path).name)
            if plant.initial_state.late_outputs:  # every role is mapped: no difference is the FMU's own start
                raise FmuError(f"{plant.initial_state.warnings[0]}; run it through a mapping file "
                               "(--mapping) with [start] late_outputs = \"start_values\"")
        except BaseException:
            plant.close()
            raise
        return plant
    return MappedPlant(fmu_path, mapping, vehicle, eta0, nu0)


def make_design(experiment: Experiment) -> Design:
    """The offline design (Sec. 2-3) for the experiment's trajectory and nominal model."""
    config = experiment.controller
    return design_controller(experiment.trajectory(), nominal_params(config, experiment.vehicle()),
                             experiment.duration_s, config)


def _shape(spec: dict[str, Any]) -> dict[str, Any]:
    return {key: value for key, value in spec.items() if key not in PLACEMENT_KEYS}


def design_mismatches(experiment: Experiment, design: Design) -> list[str]:
    """Every way `design` differs from the design this experiment would make (each changes the
    controller: its nominal points, gamma = margin x max gamma_i, or the law's model). With
    `anchor = "vehicle"` not yet resolved, the design may be placed anywhere: it is made again
    at the anchor unless placed there (`design_along`)."""
    config = experiment.controller
    found = []
    if not design.matches(nominal_params(config, experiment.vehicle())):
        found.append("the nominal model (vehicle or nominal_*_factor)")
    spec = experiment.trajectory().spec()
    if (_shape(design.trajectory_spec) != _shape(spec) if experiment.anchor_pending
            else design.trajectory_spec != spec):
        found.append("the trajectory")
    for name, ours, theirs in (("duration_s", experiment.duration_s, design.duration_s),
                               ("spacing_s", config.spacing_s, design.spacing_s),
                               ("gamma_margin", config.gamma_margin, design.gamma_margin)):
        if ours != theirs:
            found.append(f"{name} ({theirs:g} in the design, {ours:g} here)")
    choices = config.choices()
    if not all(np.array_equal(getattr(choices, k), getattr(design.choices, k)) for k in ("A11", "A12", "F", "Q0", "R")):
        found.append("the SQS choices (F, Q0, R)")
    return found


def check_design(experiment: Experiment, design: Design) -> None:
    """A ConfigError naming every mismatch unless `design` was made for this experiment."""
    mismatches = design_mismatches(experiment, design)
    if mismatches:
        raise ConfigError(f"the design file was made for another experiment: {'; '.join(mismatches)}; "
                          "run 'sqs-cosim design' with this experiment (and its --duration)")


def design_along(experiment: Experiment, design: Design | None) -> Design:
    """The design for the experiment's trajectory as placed: `design` if it was made along it,
    else a new one (an anchored trajectory's, whose placement no design file can know)."""
    if design is not None and design.trajectory_spec == experiment.trajectory().spec():
        return design
    return make_design(experiment)


class VehicleController:
    """The law as a controller process runs it on the states a vehicle sends: with `anchor =
    "vehicle"` the trajectory is placed at the first state (and the design made along it, unless
    `design` already was), and the experiment's [limits] are watched on every state
    (`limit_crossed`, before the law's step). step, adaptation_summary and theta_hat are the
    law's (SqsAdaptiveController)."""

    def __init__(self, experiment: Experiment, design: Design | None = None) -> None:
        if design is not None:
            check_design(experiment, design)  # placed anywhere, if the anchor is still to come
        self.experiment = experiment
        self._design = design
        self.law: SqsAdaptiveController | None = None
        self._watch: LimitWatch | None = None
        if not experiment.anchor_pending:
            self._start(experiment)

    def _start(self, experiment: Experiment) -> None:
        self.experiment = experiment
        self.law = make_controller(experiment, design_along(experiment, self._design))
        self._watch = LimitWatch(experiment.limits, self.law.trajectory) if experiment.limits.any else None

    def limit_crossed(self, t_s: float, eta: np.ndarray) -> str | None:
        """The limit this state crosses (`limits.crossed_limit`), None within them all; the
        first state anchors the trajectory."""
        if self.law is None:
            self._start(self.experiment.anchored(eta))
        return self._watch.check(t_s, eta) if self._watch is not None else None

    def step(self, t_s: float, eta: np.ndarray, nu: np.ndarray):
        if self.law is None:
            self._start(self.experiment.anchored(eta))
        return self.law.step(t_s, eta, nu)

    @property
    def theta_hat(self):
        return None if self.law is None else self.law.theta_hat

    def adaptation_summary(self) -> dict[str, Any]:
        if self.law is None:
            return {"theta_hat_final": None, "adaptation": None}
        return self.law.adaptation_summary()


def make_controller(experiment: Experiment, design: Design) -> SqsAdaptiveController:
    check_design(experiment, design)
    config = experiment.controller
    return SqsAdaptiveController(design, nominal_params(config, experiment.vehicle()), config,
                                 experiment.trajectory())
