"""`sqs-cosim plant`: the plant FMU and the master, with the controller across a MAVLink link.

The results folder is the in-process mode's (result.csv from the same `TrackingRecorder`,
summary.json from the same `base_summary` / `outcome_summary`, design.npz, plots), with
`mode` = "mavlink-lockstep" or "mavlink-realtime" and a `link` section: what the link
sent, received, re-sent and refused, and in real time the failsafe figures.
"""

from __future__ import annotations

import dataclasses
import inspect
import os
from pathlib import Path
from typing import Any

from ..cosim.execution import run_execution
from ..cosim.observers import ProgressObserver, TrackingRecorder
from ..cosim.plant import FmuPlant
from ..cosim.signals import stop_on_sigterm
from ..cosim.summary import write_summary
from ..cosim.timebase import Timebase
from ..errors import FmuError
from ..plant.build import ensure_plant_fmu
from ..tracking_run import base_summary, initial_state, make_design, outcome_summary, plant_start_values

from .gcs import GcsStream
from .link import Link
from .signing import load_key
from .tlog import TlogWriter
from .transport import open_transport
from .vehicle_link import LinkError, LockstepController, RealtimeController, VehicleLink

from . import messages


@dataclasses.dataclass
class LinkOptions:
    """Everything about one side's link (both sides share the flags)."""

    url: str
    system_id: int = 1
    component_id: int = 1
    peer_system_id: int = 1
    peer_component_id: int = 191
    signing_key_file: str | None = None
    link_id: int = 0
    tlog: str | None = None

    def open(self, heartbeat) -> Link:
        key = load_key(self.signing_key_file) if self.signing_key_file else None
        transport = open_transport(self.url)
        tlog = TlogWriter(self.tlog) if self.tlog else None
        return Link(transport, self.system_id, self.component_id, {(self.peer_system_id, self.peer_component_id)},
                    signing_key=key, link_id=self.link_id, tlog=tlog, heartbeat=heartbeat)


@dataclasses.dataclass
class PlantOptions:
    realtime: bool = False
    realtime_factor: float = 1.0
    retry_ms: float = 50.0
    max_retries: int = 100
    timeout_ms: float | None = None   # real time: setpoint age before the failsafe (3 periods)
    loss_s: float = 3.0               # real time: no setpoint for this long ends the run
    connect_timeout_s: float = 60.0
    gcs: str | None = None
    gcs_rate_hz: float = 10.0
    port_file: str | None = None


def _write_port_file(path: str, link: Link) -> None:
    """The actual local endpoint (port 0 = chosen by the kernel), written atomically."""
    host, port = link.transport.local_address[:2]
    tmp = f"{path}.tmp"
    with open(tmp, "w", encoding="utf-8") as handle:
        handle.write(f"{host}:{port}\n")
    os.replace(tmp, path)


def _run_paced(plant, slave, timebase, plant_steps, observers, factor):
    """run_execution with the master's real-time pacer."""
    from ..cosim.pacing import RealTimePacer

    pacer = RealTimePacer(factor)
    if "pacer" in inspect.signature(run_execution).parameters:
        return run_execution(plant, slave, timebase, plant_steps, observers, pacer=pacer), pacer
    # The master without a pacer argument: wait before each controller period instead.
    inner = slave.commands

    def paced(step, time_us, plant_):
        pacer.wait_until(time_us / 1e6)
        return inner(step, time_us, plant_)

    slave.commands = paced
    pacer.start()
    return run_execution(plant, slave, timebase, plant_steps, observers), pacer


def run_plant(experiment, out_dir: Path, link_options: LinkOptions, options: PlantOptions,
              design=None, plots: bool = True, progress: bool = False) -> dict[str, Any]:
    out_dir.mkdir(parents=True, exist_ok=True)
    design = design if design is not None else make_design(experiment)
    design.save(out_dir / "design.npz")
    timebase = Timebase.from_seconds(experiment.plant_step_s, experiment.controller.dt_s)
    plant_steps = timebase.steps_for(experiment.duration_s)
    eta0, nu0 = initial_state(experiment)
    fmu_path = ensure_plant_fmu(experiment.fmi_version)
    mode = "mavlink-realtime" if options.realtime else "mavlink-lockstep"

    summary = base_summary(experiment, design, mode)
    summary["fmu"] = str(fmu_path)
    summary["link_url"] = link_options.url
    summary["signing"] = bool(link_options.signing_key_file)
    summary_path = out_dir / "summary.json"
    write_summary(summary_path, summary)

    link = link_options.open(lambda: messages.vehicle_heartbeat())
    gcs = None
    vehicle = None
    try:
        if options.gcs:
            gcs_link = Link(open_transport(options.gcs), link_options.system_id, link_options.component_id, None,
                            heartbeat=lambda: messages.vehicle_heartbeat())
            gcs = GcsStream(gcs_link, options.gcs_rate_hz)
        vehicle = VehicleLink(link, gcs)
        if options.port_file:
            _write_port_file(options.port_file, link)
        if options.realtime:
            slave = RealtimeController(vehicle, timebase.controller_period_us, options.timeout_ms, options.loss_s)
        else:
            slave = LockstepController(vehicle, options.retry_ms, options.max_retries)
        recorder = TrackingRecorder(out_dir / "result.csv", experiment.trajectory())
        observers = [recorder] + ([ProgressObserver(plant_steps // timebase.decimation)] if progress else [])
        with stop_on_sigterm():
            try:
                vehicle.wait_for_controller(options.connect_timeout_s)
            except (LinkError, KeyboardInterrupt) as exc:
                recorder.on_finish(None)
                summary.update(reason=str(exc) if isinstance(exc, LinkError) else "interrupted (SIGINT)",
                               steps=0, link=vehicle.report())
                write_summary(summary_path, summary)
                return summary
            with FmuPlant(fmu_path, plant_start_values(experiment.vehicle(), experiment.controller.layout,
                                                       eta0, nu0)) as plant:
                if options.realtime:
                    outcome, pacer = _run_paced(plant, slave, timebase, plant_steps, observers,
                                                options.realtime_factor)
                    summary["pacing"] = pacer.summary()
                else:
                    outcome = run_execution(plant, slave, timebase, plant_steps, observers)
                try:
                    summary["clamped_steps"] = plant.slave.get_value("clamped_steps")
                except FmuError:
                    summary["clamped_steps"] = None
            vehicle.finish()
        summary.update(outcome_summary(outcome))
        summary.update(recorder.metrics())
        output = slave.last_output
        summary["theta_hat_final"] = output.theta_hat if output is not None else None
    finally:
        if vehicle is not None:
            summary["link"] = vehicle.report()
        write_summary(summary_path, summary)
        link.close()
        if gcs is not None:
            gcs.close()
    if plots:
        from ..plots import plot_run

        plot_run(out_dir / "result.csv", out_dir, title=f"{experiment.name}: {mode}")
    return summary
