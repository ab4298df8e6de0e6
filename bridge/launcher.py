"""`sqs-cosim run` (MAVLink): the plant and the controller as two processes on loopback.

Each child is handed its part of the checked plan (`launch_plan.LaunchPlan`) as one JSON
document on its stdin (`sqs-cosim plant --plan -`), followed by the run's key. Ports are never
guessed: the plant binds udp:127.0.0.1:0, the kernel picks a free port, the plant writes it to
a file, and only then is the controller started, pointed at it. Both children die with the
launcher (`children`: PR_SET_PDEATHSIG) and are stopped by it on any exit, so no process
outlives the run and no port stays bound. If one side dies, the other is
stopped, the partial results stay, summary.json says which side died and why, and the
exit status is 1.

Results: ONE folder: the plant's result.csv, summary.json (with the controller's link
figures merged in under link.controller, and the exit of each process under processes),
design.npz, plots, and plant.log / controller.log with what each side printed.
"""

from __future__ import annotations

import shutil
import signal
import tempfile
from pathlib import Path
from typing import Any

from ..controller.offline_design import Design
from ..cpu_affinity import AUTO, allowed_cpus, check_cpu, choose_loop_cpu, format_cpus
from ..output_paths import make_output_folder
from ..results_lock import results_folder_lock
from ..run_setup import check_design, make_design
from .children import CONTROLLER_REPORT_NAME, Supervision, interrupt
from .launch_plan import LaunchPlan
from .launch_summary import merge_results
from .signing import new_key

PORT_FILE_NAME = "plant.port"  # the plant writes the port it bound here, in the run's private folder
PRIVATE_PREFIX = ".sqs-cosim-run-"
ARDUSUB_PARAMS_NAME = "ardusub_params.toml"  # the emulated vehicle's setup for the run, in its folder


def _ardusub_params(plan: LaunchPlan) -> Path | None:
    """The emulated ArduSub's parameter file for the run: the user's, and for rc_passthrough
    SERVO1..8_FUNCTION = RCIN9..16 unless the user's file sets them (the setup a user makes
    on a real vehicle before passthrough)."""
    from ..tomlfile import read_toml
    from .ardusub.constants import servo_rcin

    user = plan.vehicle.ardusub_params
    if plan.vehicle.autopilot != "ardusub":
        return None
    if plan.station is None or plan.station.input != "rc_passthrough":
        return Path(user).resolve() if user else None
    data = read_toml(user, "ArduSub parameter file") if user else {}
    params = {f"SERVO{n}_FUNCTION": servo_rcin(8 + n) for n in range(1, 9)} | dict(data.get("params") or {})
    lines = ["# written by sqs-cosim run --ardusub-input rc_passthrough: outputs 1..8 follow RCIN9..RCIN16",
             "[params]"] + [f"{name} = {value!r}" for name, value in params.items()]
    emulation = data.get("emulation") or {}
    if emulation:
        lines += ["", "[emulation]"] + [f"{key} = {'true' if value else 'false'}" for key, value in emulation.items()]
    path = plan.out_dir / ARDUSUB_PARAMS_NAME
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _loop_cpu(plan: LaunchPlan, allowed: frozenset[int] | None) -> int | None:
    """The CPU the plant and the controller share (`sqs_cosim.cpu_affinity`), None: unpinned.
    AUTO pins only where it helps: a generic lockstep run (the two sides take turns) on a
    machine with CPUs to spare for the result writer. `allowed`: this process's CPUs."""
    if plan.cpu is None:
        return None
    if plan.cpu != AUTO:
        check_cpu(plan.cpu, allowed)
        return plan.cpu
    lockstep = plan.vehicle.autopilot == "generic" and not plan.run.realtime
    if not lockstep or allowed is None or len(allowed) < 2:
        return None
    return choose_loop_cpu(allowed)


def _placement(loop_cpu: int | None, allowed: frozenset[int] | None) -> dict[str, Any]:
    """summary.json's cpu_affinity: where the processes were allowed to run."""
    if loop_cpu is None:
        return {"plant_and_controller": None, "result_writer": None}
    writer = (allowed or frozenset()) - {loop_cpu}
    return {"plant_and_controller": loop_cpu, "result_writer": format_cpus(writer) if writer else None}


def _design(plan: LaunchPlan) -> Design:
    """The design both sides use: the given one, checked against the experiment, or made now, once."""
    if plan.run.design_file is not None:
        design = Design.load(plan.run.design_file)
        check_design(plan.experiment, design)
        return design
    return make_design(plan.experiment)


def _prepare_folder(plan: LaunchPlan, design: Design) -> Path:
    """The results folder (locked) without a previous run's files, and the design in it; its path."""
    for stale in ("summary.json", "result.csv", CONTROLLER_REPORT_NAME):
        (plan.out_dir / stale).unlink(missing_ok=True)
    for folder in plan.out_dir.glob(PRIVATE_PREFIX + "*"):  # a killed run's: the lock says it is over
        shutil.rmtree(folder, ignore_errors=True)
    design_file = plan.out_dir / "design.npz"
    design.save(design_file)
    return design_file


def _run_children(plan: LaunchPlan, design_file: Path, loop_cpu: int | None) -> Supervision:
    """Start the plant, then the controller pointed at the port it bound; watch both; stop both."""
    # In a folder of this run's own (mode 0700, a fresh name), never shared, so two runs cannot
    # cross-wire; inside the results folder, so that nothing outside it outlives a SIGKILLed run.
    private = Path(tempfile.mkdtemp(prefix=PRIVATE_PREFIX, dir=plan.out_dir))
    port_file = private / PORT_FILE_NAME
    # A fresh key per run, handed to both children on their stdin: never on disk or in argv.
    key_line = new_key().hex().encode() + b"\n" if plan.signing and plan.signing_key_file is None else b""
    supervision = Supervision(plan.out_dir, key_line)
    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        plant = supervision.start("plant", plan.plant_document(design_file, port_file, _ardusub_params(plan),
                                                               loop_cpu))
        address = supervision.plant_address(plant, port_file)
        if address is not None:
            controller = supervision.start("controller", plan.controller_document(
                design_file, address, plan.out_dir / CONTROLLER_REPORT_NAME, loop_cpu))
            supervision.watch(plant, controller)
    except KeyboardInterrupt:
        supervision.interrupted = "interrupted (launcher stopped by a signal)"
    finally:
        signal.signal(signal.SIGTERM, previous)
        supervision.stop()
        shutil.rmtree(private, ignore_errors=True)
    return supervision


def launch(plan: LaunchPlan) -> dict[str, Any]:
    """Run both sides into plan.out_dir (the plan is checked: `LaunchPlan`); the summary,
    also in summary.json."""
    allowed = allowed_cpus()
    loop_cpu = _loop_cpu(plan, allowed)
    design = _design(plan)  # a wrong design file is refused before the folder is made
    out = make_output_folder(plan.out_dir)
    with results_folder_lock(out):  # the children write under it (`results_lock`: their parent holds it)
        design_file = _prepare_folder(plan, design)
        done = _run_children(plan, design_file, loop_cpu)
        summary = _merge_results(plan, out, done.codes, done.died, done.interrupted, _placement(loop_cpu, allowed))
        if plan.run.plots and summary.get("steps") and (out / "result.csv").exists():
            from ..plots import plot_run

            plot_run(out / "result.csv", out, title=f"{plan.experiment.name}: {summary['mode']}")
    return summary


def _merge_results(options: LaunchPlan, out: Path, codes: dict, died, interrupted: str,
                   placement: dict[str, Any]) -> dict[str, Any]:
    """summary.json with the controller's report and each process's exit merged in (`launch_summary`)."""
    return merge_results(out / "summary.json", out / CONTROLLER_REPORT_NAME, _mode_name(options), codes, died,
                         interrupted, placement)


def _mode_name(options: LaunchPlan) -> str:
    """summary.json's mode when the plant wrote none."""
    if options.vehicle.autopilot == "ardusub":
        return f"ardusub-{options.station.input}" if options.station is not None else "ardusub"
    return "mavlink-realtime" if options.vehicle.realtime else "mavlink-lockstep"
