"""The one run skeleton of every mode: in-process, MAVLink lockstep, MAVLink real time.

`run_tracking` sets up, once, everything an experiment means: the plant (our FMU, or a
third-party FMU with its mapping), the design, the manipulators, pacing, the recorder, the
progress line and summary.json. A mode supplies only its controller slave (`ControllerMode`):
the law in this process (`InProcessMode`), or the link to a controller process
(`sqs_cosim.bridge.plant_process.VehicleLinkMode`). So manipulators, pacing and every summary
key act and read the same in every mode.

What the results folder holds: result.csv (one row per controller period, written as the run
goes), summary.json (written "running" at the start, rewritten with the outcome at the end,
so a run that dies says so), design.npz and, unless disabled, the plots.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable, Protocol

from .controller.offline_design import Design
from .cosim.execution import ControllerSlave, InProcessController, Outcome, run_execution
from .cosim.manipulators import make_manipulators
from .cosim.mapping import PlantMapping
from .cosim.observers import ProgressObserver, TrackingRecorder
from .cosim.pacing import RealTimePacer
from .cosim.stop_signals import STUCK_GRACE_S, RunStopped, stop_on_sigterm
from .cosim.summary import RUNNING, write_summary
from .cosim.summary_schema import Key, Section
from .cosim.timebase import Timebase
from .errors import FmuError, SqsCosimError
from .experiment import Experiment
from .output_paths import check_output_folder, make_output_folder
from .plant.build import ensure_plant_fmu
from .run_setup import check_design, make_controller, make_design, make_plant

IN_PROCESS = "in-process"


class ControllerMode(Protocol):
    """What a mode brings to the skeleton: its controller slave, and what it adds to the summary."""

    name: str  # summary.json's "mode"

    def open(self) -> None:
        """Acquire what the mode needs (sockets), before any file is written: a mode that
        cannot open leaves nothing behind."""

    def connect(self, experiment: Experiment, design: Design, timebase: Timebase) -> ControllerSlave:
        """The controller slave, ready for the first period (a remote one: connected). A
        `SqsCosimError` or an interruption here ends the run incomplete, with no step."""

    def finish(self, outcome: Outcome) -> dict[str, Any]:
        """After the last period (or a failed `connect`): the summary keys the mode adds."""

    def close(self) -> None:
        """Release what `connect` opened; called once, whatever happened."""


class InProcessMode:
    """The SQS-adaptive controller in this process (no sockets)."""

    name = IN_PROCESS

    def __init__(self) -> None:
        self._controller = None

    def open(self) -> None:
        pass

    def connect(self, experiment: Experiment, design: Design, timebase: Timebase) -> InProcessController:
        self._controller = make_controller(experiment, design)
        return InProcessController(self._controller)

    def finish(self, outcome: Outcome) -> dict[str, Any]:
        if self._controller is None:
            return CONTROLLER_SECTION.values(theta_hat_final=None, adaptation=None)
        return CONTROLLER_SECTION.values(**self._controller.adaptation_summary())

    def close(self) -> None:
        pass


# summary.json's sections of the skeleton's producers (`cosim.summary_schema`; the whole
# schema, with the bridge's sections, is `sqs_cosim.bridge.summary_schema`).

MODE_SECTION = Section("mode", "the mode's `name`; ArduSubMode.finish names the input", (
    Key("mode", "string", "", "in-process, mavlink-lockstep, mavlink-realtime, or ardusub-INPUT (the input that "
        "drove the emulated ArduSub: manual_control, rc_passthrough; plain ardusub when none did)"),
))

RUN_SECTION = Section("run", "tracking_run.outcome_summary", (
    Key("complete", "boolean", "", "the run went through its whole duration"),
    Key("reason", "string", "", "why an incomplete run ended (\"running\" while it runs); \"\" when complete"),
    Key("steps", "integer", "", "controller periods run", when=frozenset({"finished"})),
    Key("plant_steps", "integer", "", "plant (FMU) steps run", when=frozenset({"finished"})),
    Key("sim_time_s", "number", "s", "simulated time reached", when=frozenset({"finished"})),
    Key("wall_time_s", "number", "s", "wall-clock time of the periods", when=frozenset({"finished"})),
    Key("real_time_factor", "number|null", "", "sim_time_s / wall_time_s (null before any period)",
        when=frozenset({"finished"})),
))

PACING_SECTION = Section("pacing", "tracking_run.pacing_summary, outcome_summary", (
    Key("realtime_factor", "number", "", "simulated seconds per wall-clock second the run was paced to",
        when=frozenset({"paced"})),
    Key("overruns", "integer", "", "controller periods that ended more than 1 ms after their wall-clock time",
        when=frozenset({"paced", "finished"})),
    Key("max_lateness_ms", "number", "ms", "the largest lateness of a period's end", when=frozenset({"paced", "finished"})),
))

EXPERIMENT_SECTION = Section("experiment", "tracking_run.base_summary", (
    Key("experiment", "string", "", "the experiment's name"),
    Key("experiment_file", "string|null", "", "the experiment file it was read from"),
    Key("fmi_version", "integer", "", "the FMI version of our plant FMU (2 or 3)"),
    Key("layout", "string", "", "the thruster layout: heavy8 or six"),
    Key("gamma", "number", "1/s", "the design's gamma (1.1 x max gamma_i by default)"),
    Key("gamma_i_min", "number", "1/s", "the smallest gamma_i of the nominal points"),
    Key("gamma_i_max", "number", "1/s", "the largest gamma_i of the nominal points"),
    Key("Gamma", "number|array", "", "the adaptation gain: a scalar or 18 values"),
    Key("nominal_added_mass_factor", "number", "", "the nominal model's added mass over the vehicle's"),
    Key("nominal_damping_factor", "number", "", "the nominal model's damping over the vehicle's"),
    Key("initial_error_eta", "array", "m, rad", "reference minus actual at t = 0: x, y, z, phi, theta, psi"),
    Key("trajectory", "object", "", "the experiment's [trajectory] table"),
    Key("controller_period_s", "number", "s", "the controller's period"),
    Key("plant_step_s", "number", "s", "the plant FMU's communication step"),
    Key("duration_s", "number", "s", "the duration asked for"),
    Key("manipulators", "array", "", "the validated [[manipulator]] tables"),
))

PLANT_START_FIELDS = (
    Key("initial_state", "string", "", "where the t = 0 state comes from: experiment, or the plant's own"),
    Key("late_outputs", "boolean", "", "the plant reports its state only after its first step"),
    Key("unmapped_roles", "array", "", "state roles the mapping leaves to the plant"),
    Key("tolerance", "number", "", "the tolerance the plant's start state is held to"),
    Key("eta0", "array", "m, rad", "the state t = 0 starts from: position and Euler angles"),
    Key("nu0", "array", "m/s, rad/s", "the same: body velocities and rates"),
    Key("experiment_eta0", "array", "m, rad", "the experiment's own start position and angles"),
    Key("experiment_nu0", "array", "m/s, rad/s", "the experiment's own start velocities and rates"),
    Key("differences", "array", "", "where the plant's start differs from the experiment's: role, component, "
        "unit, plant, experiment, mapped"),
)

PLANT_SECTION = Section("plant", "tracking_run.plant_summary, _run_periods", (
    Key("fmu", "string|null", "", "the plant FMU's path (null for an SSP system)"),
    Key("ssp", "object|null", "", "the SSP system: file, system, scheme, order, components, connections "
        "(null for one FMU)"),
    Key("mapping", "string", "", "the mapping file, or built-in"),
    Key("plant_start", "object", "", "the state t = 0 starts from and how it was settled (`mapping_start`)",
        fields=PLANT_START_FIELDS),
    Key("warnings", "array", "", "what the plant's start settled with a warning"),
    Key("clamped_steps", "integer|null", "", "our FMU's own count of steps with a clamped input; null for "
        "another plant, or an FMU that refuses the read", when=frozenset({"finished"})),
))

ADAPTATION_FIELDS = (
    Key("update", "string", "", "the adaptation update: normalized or euler"),
    Key("beyond_paper", "array", "", "what the run adds to the paper's law, as the figure titles say it"),
    Key("steps", "integer", "", "controller steps of the adaptation"),
    Key("steps_at_bound", "integer", "", "steps after which some estimate sat on a face of its projection box"),
    Key("theta_hat_norm_final", "number", "", "|Theta_hat| after the last step"),
    Key("theta_hat_drift_final_third", "number", "", "|Theta_hat(end) - Theta_hat at two thirds of the steps|"),
    Key("restoring_hat_final", "number|null", "N", "the buoyancy-error estimate (null without buoyancy adaptation)"),
    Key("restoring_hat_drift_final_third", "number|null", "N", "its change over the final third"),
    Key("disturbance_hat_final", "array|null", "N, N m", "the disturbance estimate [f_N, f_E, f_D, m_K, m_M, m_N] "
        "(null without disturbance adaptation)"),
    Key("pe_window_s", "number", "s", "the excitation window"),
    Key("pe_lambda_min", "number", "(m/s^2)^2", "smallest eigenvalue of the mean of Ybar^T Ybar over the last window"),
    Key("pe_lambda_max", "number", "(m/s^2)^2", "largest eigenvalue of the same"),
    Key("pe_excited_directions", "integer", "", "directions with sqrt(lambda) >= 1 mm/s^2"),
)

CONTROLLER_SECTION = Section("controller", "InProcessMode.finish, the controller's report "
                             "(SqsAdaptiveController.adaptation_summary)", (
    Key("theta_hat_final", "array|null", "", "the 18 parameter estimates after the last step (null without a "
        "controller step or, ArduSub, without the controller's report)", when=frozenset({"finished"})),
    Key("adaptation", "object|null", "", "the health of the adaptation (null when the controller never started)",
        when=frozenset({"reported"}), fields=ADAPTATION_FIELDS),
))


def base_summary(experiment: Experiment, design: Design, mode: str) -> dict[str, Any]:
    config = experiment.controller
    return (MODE_SECTION.values(mode=mode) | RUN_SECTION.part(complete=False, reason=RUNNING)
            | EXPERIMENT_SECTION.values(
                experiment=experiment.name,
                experiment_file=experiment.origin,
                fmi_version=experiment.fmi_version,
                layout=config.layout,
                gamma=design.gamma,
                gamma_i_min=float(design.gamma_i.min()),
                gamma_i_max=float(design.gamma_i.max()),
                Gamma=config.adaptation_gain,
                nominal_added_mass_factor=config.nominal_added_mass_factor,
                nominal_damping_factor=config.nominal_damping_factor,
                initial_error_eta=experiment.initial_error,
                trajectory=experiment.trajectory_spec,
                controller_period_s=config.dt_s,
                plant_step_s=experiment.plant_step_s,
                duration_s=experiment.duration_s,
                manipulators=list(experiment.manipulators),
            ))


def plant_summary(plant, fmu_path: Path | None, ssp_path: Path | None, mapping: PlantMapping | None) -> dict[str, Any]:
    """The plant's keys known at the start (clamped_steps comes at the end)."""
    return PLANT_SECTION.part(
        fmu=str(fmu_path) if fmu_path is not None else None,
        ssp=plant.slave.summary() if ssp_path is not None else None,  # the system, its scheme
        mapping=mapping.origin if mapping is not None else "built-in",
        plant_start=plant.initial_state.summary(),  # the state t = 0 starts from
        warnings=list(plant.initial_state.warnings),
    )


def pacing_summary(pacer: RealTimePacer | None) -> dict[str, Any]:
    return {} if pacer is None else PACING_SECTION.part(realtime_factor=pacer.factor)


def outcome_summary(outcome: Outcome) -> dict[str, Any]:
    paced = {} if outcome.overruns is None else PACING_SECTION.part(
        overruns=outcome.overruns, max_lateness_ms=outcome.max_lateness_s * 1e3)
    return paced | RUN_SECTION.values(
        complete=outcome.complete,
        reason=outcome.reason if not outcome.complete else "",
        steps=outcome.controller_steps,
        plant_steps=outcome.plant_steps,
        sim_time_s=outcome.sim_time_s,
        wall_time_s=outcome.wall_time_s,
        real_time_factor=outcome.real_time_factor,
    )


def _clamped_steps(plant) -> dict[str, Any]:
    """The plant's own count of clamped commands, through its interface (FmuPlant, MappedPlant)."""
    return PLANT_SECTION.part(clamped_steps=plant.clamped_steps)


@dataclasses.dataclass(frozen=True)
class _RunPlan:
    """What `run_tracking` settled before anything was opened or written."""

    experiment: Experiment
    out_dir: Path
    mode: ControllerMode
    design: Design | None
    fmu_path: Path | None
    ssp_path: Path | None
    mapping: PlantMapping | None
    user_plant: bool
    timebase: Timebase
    plant_steps: int
    pacer: RealTimePacer | None
    progress: bool
    result_csv: bool
    writer_cpus: frozenset[int] | None
    when_stuck: Callable[[dict[str, Any]], None] | None = None

    @property
    def summary_path(self) -> Path:
        return self.out_dir / "summary.json"


def run_tracking(experiment: Experiment, out_dir: Path, mode: ControllerMode, *, design: Design | None = None,
                 fmu_path: Path | None = None, mapping: PlantMapping | None = None,
                 realtime_factor: float | None = None, plots: bool = True, progress: bool = True,
                 ssp_path: Path | None = None, result_csv: bool = True,
                 writer_cpus: frozenset[int] | None = None,
                 when_stuck: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Run the experiment with `mode`'s controller; return the summary (also in summary.json).

    `fmu_path` and `mapping` swap in another plant FMU (default: our FMU of the experiment's
    FMI version, built-in mapping), `ssp_path` and `mapping` an SSP system of FMUs;
    `realtime_factor` paces the run to wall time x factor; `result_csv` False keeps the
    figures but writes no result.csv (nor plots); `writer_cpus` places the result writer's
    process (`sqs_cosim.cpu_affinity`: off the CPU a lockstep plant is pinned to).

    `when_stuck(summary)`: for a command-line run. When a Ctrl-C or SIGTERM finds the loop
    inside a call that does not return (a plant FMU's doStep that hangs: no Python code runs in
    that thread again), the results folder is finished from another thread anyway (result.csv
    flushed, summary.json incomplete with the reason) and when_stuck gets the summary, to
    report it and end the process."""
    check_output_folder(out_dir)
    timebase = Timebase.from_seconds(experiment.plant_step_s, experiment.controller.dt_s)
    user_plant = fmu_path is not None or ssp_path is not None  # held to its mapping first
    if ssp_path is not None:
        ssp_path = Path(ssp_path).resolve()
    elif fmu_path is not None:
        fmu_path = Path(fmu_path).resolve()
    else:
        fmu_path = ensure_plant_fmu(experiment.fmi_version)
    if design is not None:
        check_design(experiment, design)  # a wrong design file fails before any file is written
    plan = _RunPlan(experiment, out_dir, mode, design, fmu_path, ssp_path, mapping,
                    user_plant=user_plant,
                    timebase=timebase, plant_steps=timebase.steps_for(experiment.duration_s),
                    pacer=RealTimePacer(realtime_factor) if realtime_factor is not None else None,
                    progress=progress, result_csv=result_csv, writer_cpus=writer_cpus, when_stuck=when_stuck)
    with stop_on_sigterm():  # from here a SIGTERM unwinds (FMU freed, summary written once there is one)
        summary = _run_with_files(plan)
    if plots and result_csv and summary["steps"]:
        from .plots import plot_run

        plot_run(out_dir / "result.csv", out_dir, title=f"{experiment.name}: {mode.name}")
    return summary


def _run_with_files(plan: _RunPlan) -> dict[str, Any]:
    """Open the mode and the plant (either may refuse, before any file), then write the
    results folder and run the periods; the summary."""
    experiment, out_dir, mode, pacer = plan.experiment, plan.out_dir, plan.mode, plan.pacer
    mode.open()
    try:
        plant = make_plant(experiment, plan.fmu_path, plan.mapping, checked=plan.user_plant,
                           ssp_path=plan.ssp_path)  # and a bad FMU
        with plant:
            make_output_folder(out_dir)
            design = plan.design if plan.design is not None else make_design(experiment)
            design.save(out_dir / "design.npz")
            summary = (base_summary(experiment, design, mode.name)
                       | plant_summary(plant, plan.fmu_path, plan.ssp_path, plan.mapping) | pacing_summary(pacer))
            write_summary(plan.summary_path, summary)  # complete: false until the run says otherwise
            try:
                _run_periods(plan, design, plant, summary)
            finally:
                write_summary(plan.summary_path, summary)
    finally:
        mode.close()
    return summary


def _run_periods(plan: _RunPlan, design: Design, plant, summary: dict[str, Any]) -> None:
    """Connect the mode's controller, run the periods, and put the outcome into `summary`."""
    experiment, mode, timebase = plan.experiment, plan.mode, plan.timebase
    recorder = TrackingRecorder(plan.out_dir / "result.csv" if plan.result_csv else None, experiment.trajectory(),
                                plan.writer_cpus, plan.summary_path)
    observers = [recorder] + ([ProgressObserver(plan.plant_steps // timebase.decimation)] if plan.progress else [])
    try:
        slave = mode.connect(experiment, design, timebase)
    except (SqsCosimError, RunStopped, KeyboardInterrupt) as exc:
        outcome = Outcome.not_started("interrupted (SIGINT)" if isinstance(exc, KeyboardInterrupt) else str(exc))
        recorder.on_finish(outcome)
    else:
        on_stuck = None if plan.when_stuck is None else _on_stuck(plan, summary, recorder, time.perf_counter())
        outcome = run_execution(plant, slave, timebase, plan.plant_steps, observers, pacer=plan.pacer,
                                manipulators=make_manipulators(experiment.manipulators), on_stuck=on_stuck)
    summary.update(_clamped_steps(plant))
    summary.update(outcome_summary(outcome))
    summary.update(recorder.metrics())
    summary.update(mode.finish(outcome))


def _on_stuck(plan: _RunPlan, summary: dict[str, Any], recorder: TrackingRecorder,
              started: float) -> Callable[[str], None]:
    """What a stop signal the loop cannot answer does (`stop_signals.stop_at_period_end`), in
    the guard's thread: the outcome of the periods recorded, result.csv flushed, the mode
    finished, summary.json written, then `plan.when_stuck`. The stuck plant is not touched."""
    def on_stuck(signal_reason: str) -> None:
        steps = recorder.steps
        timebase = plan.timebase
        outcome = Outcome(complete=False, reason=f"{signal_reason}, with the plant inside a call that did not "
                                                 f"return for {STUCK_GRACE_S:g} s (a hung FMU doStep?)",
                          controller_steps=steps, plant_steps=steps * timebase.decimation,
                          sim_time_s=timebase.time_s(steps * timebase.decimation),
                          wall_time_s=time.perf_counter() - started)
        summary.update(PLANT_SECTION.part(clamped_steps=None))  # the stuck plant is not asked
        summary.update(outcome_summary(outcome))
        try:
            recorder.on_finish(outcome)  # waits for the result writer: every row sent is on disk
            summary.update(recorder.metrics())
            summary.update(plan.mode.finish(outcome))
            write_summary(plan.summary_path, summary)
        finally:  # whatever failed above, the process must still end: its loop never will
            plan.when_stuck(summary)

    return on_stuck


def run_in_process(experiment: Experiment, out_dir: Path, design: Design | None = None, plots: bool = True,
                   progress: bool = True, *, fmu_path: Path | None = None, mapping: PlantMapping | None = None,
                   realtime_factor: float | None = None, ssp_path: Path | None = None,
                   result_csv: bool = True,
                   when_stuck: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """`run_tracking` with the controller in this process."""
    return run_tracking(experiment, out_dir, InProcessMode(), design=design, fmu_path=fmu_path, mapping=mapping,
                        realtime_factor=realtime_factor, plots=plots, progress=progress, ssp_path=ssp_path,
                        result_csv=result_csv, when_stuck=when_stuck)
