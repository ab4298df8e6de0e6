"""What a worker process runs for one case: the files of the task written on this machine,
the experiment read from its resolved dict, and the run skeleton in process
(`run_tracking` with `InProcessMode`), in a temporary folder. The result carries the summary's figures back and,
when the case's folder is kept, that folder as a zip: no filesystem is shared with the client.

A case that fails (an FMU error, a diverging run, its timeout, a bug) is a result with
complete = false and the reason; nothing a case does raises out of `run_case`.

A case with a timeout that is still running well past it (`hung_after_s`) is stuck in a call
that never returns (an FMU's doStep that loops forever: the deadline is read between controller
periods, so nothing else keeps a case that long). No thread can be stopped inside a C call, so
the worker process ends itself, after logging the case and why under HUNG_EVENT; its nanny
starts a fresh worker and the client records the case as failed with that reason
(`engine.run_cases`). A worker without a nanny is left as it is: nothing would replace it.
Before it ends, the watchdog removes the case's temporary folder and the extracted FMUs of its
process (the hung call keeps its open files, which the system deletes when the process ends).

Each case logs STARTED_EVENT with its task key and worker as it starts, so that when a worker
process dies (a crashing FMU) the client knows which of the cases the scheduler had given that
worker was the one running, and records it instead of letting Dask run it again elsewhere.
"""

from __future__ import annotations

import dataclasses
import io
import math
import os
import shutil
import socket
import tempfile
import threading
import time
import zipfile
from pathlib import Path
from typing import Any

from ..cosim.execution import InProcessController
from ..cosim.stop_signals import RunStopped
from ..errors import SqsCosimError
from ..experiment import experiment_from_dict
from ..fmu.slave import remove_extractions_of_this_process
from ..mapping.plant_mapping import load_mapping
from ..run_plan import FMU, PlantSource, RunOptions
from ..tracking_run import InProcessMode, run_tracking
from .files import FilePayload, materialize

# The summary's figures that cases.csv keeps, in its column order.
FIGURES = ("complete", "reason", "rms_position_error_m", "rms_position_error_final_third_m",
           "max_position_error_m", "final_position_error_m", "rms_attitude_error_rad",
           "saturated_steps", "wall_time_s")

# One case at a time per process, whatever the worker's thread count: pyplot's state (the
# plots of a kept folder) is process-global.
_ONE_CASE = threading.Lock()

HUNG_EVENT = "sqs-cosim-hung-case"  # the Dask event topic of cases that ended their worker
STARTED_EVENT = "sqs-cosim-case-started"  # ... of cases starting, with their worker's address
HUNG_GRACE_MIN_S = 5.0
EXIT_HUNG = 70                      # the worker's exit status then (EX_SOFTWARE)
EVENT_DELIVERY_S = 1.0              # time for the event to reach the scheduler before the exit


def hung_after_s(timeout_s: float) -> float:
    """How long a case with `timeout_s` runs before it counts as stuck: a controller period
    takes milliseconds, so 5 s (or a tenth of the timeout, if longer) past it is no slow step."""
    return timeout_s + max(HUNG_GRACE_MIN_S, 0.1 * timeout_s)


def hung_reason(timeout_s: float) -> str:
    return (f"timeout: the case ran longer than {timeout_s:g} s inside a call that did not return "
            f"(an FMU's doStep?); its worker process was restarted")


CRASH_REASON = ("its worker process died while running the case (a crashing FMU?); the case was not run "
                "again, and the worker was restarted if it has a nanny")


@dataclasses.dataclass(frozen=True)
class CaseTask:
    case_id: str
    experiment: dict            # the resolved experiment; its files' paths are replaced by the payloads
    origin: str                 # the experiment's name in messages and in summary.json
    vehicle: FilePayload
    plant: FilePayload          # the FMU, or the SSP system as one .ssp
    mapping: FilePayload | None
    nominal_vehicle: FilePayload | None = None  # replaces controller.nominal_vehicle
    keep: bool = False          # send the case's folder back
    plots: bool = False         # draw tracking.png and errors.png in it (as `run` does)
    timeout_s: float | None = None
    plant_kind: str = FMU       # run_plan.FMU (ours too, with its built-in mapping) or SSP


@dataclasses.dataclass(frozen=True)
class CaseResult:
    case_id: str
    figures: dict[str, Any]     # FIGURES
    folder_zip: bytes | None = dataclasses.field(default=None, repr=False)
    worker: str = ""            # host:pid that ran it
    task_s: float = 0.0         # the whole task on the worker: files, design, run, packing

    @property
    def complete(self) -> bool:
        return bool(self.figures.get("complete"))


def failed_figures(reason: str) -> dict[str, Any]:
    nan = math.nan
    return {"complete": False, "reason": reason, "rms_position_error_m": nan,
            "rms_position_error_final_third_m": nan, "max_position_error_m": nan,
            "final_position_error_m": nan, "rms_attitude_error_rad": nan, "saturated_steps": 0,
            "wall_time_s": nan}


class _DeadlineController:
    """The in-process controller, which ends the run once the case is past its deadline. The
    master turns RunStopped into an incomplete outcome with this reason, between periods, so
    the steps run so far are recorded as for any stopped run; the commands are untouched."""

    def __init__(self, inner: InProcessController, deadline: float, timeout_s: float) -> None:
        self._inner, self._deadline, self._timeout_s = inner, deadline, timeout_s

    def commands(self, step: int, time_us: int, plant):
        if time.perf_counter() > self._deadline:
            raise RunStopped(f"timeout: the case ran longer than {self._timeout_s:g} s")
        return self._inner.commands(step, time_us, plant)

    @property
    def last_output(self):
        return self._inner.last_output


class DeadlineMode(InProcessMode):
    """In-process, with the case's timeout counted from the start of the run (design included)."""

    def __init__(self, timeout_s: float) -> None:
        super().__init__()
        self._timeout_s = timeout_s
        self._deadline = math.inf

    def open(self) -> None:
        self._deadline = time.perf_counter() + self._timeout_s

    def connect(self, experiment, design, timebase):
        return _DeadlineController(super().connect(experiment, design, timebase), self._deadline, self._timeout_s)


def _zip_folder(folder: Path) -> bytes:
    buffer = io.BytesIO()
    # Level 1: result.csv compresses about 3x at a fraction of the default level's time.
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(folder).as_posix())
    return buffer.getvalue()


def _run(task: CaseTask, out_dir: Path) -> dict[str, Any]:
    data = dict(task.experiment)
    data["experiment"] = dict(data["experiment"], vehicle=str(materialize(task.vehicle)))
    if task.nominal_vehicle is not None:
        data["controller"] = dict(data["controller"], nominal_vehicle=str(materialize(task.nominal_vehicle)))
    experiment = experiment_from_dict(data, origin=task.origin)
    mapping = load_mapping(materialize(task.mapping)) if task.mapping is not None else None
    plant = PlantSource(task.plant_kind, path=materialize(task.plant), mapping=mapping)
    # A case whose folder is not kept needs its figures only: no result.csv, no writer process.
    options = RunOptions(plots=task.plots, progress=False, result_csv=task.keep)
    mode = InProcessMode() if task.timeout_s is None else DeadlineMode(task.timeout_s)
    return run_tracking(experiment, out_dir, mode, plant, options)


class HungCaseWatchdog:
    """Ends this Dask worker's process if the case is still running `hung_after_s(timeout_s)`
    after the watchdog started (see the module doc); `worker` None: never. The event names
    the case and the task's key, which is unique to one sweep on a shared cluster."""

    def __init__(self, case_id: str, timeout_s: float | None, worker=None, end_process=os._exit) -> None:
        self.case_id, self.timeout_s = case_id, timeout_s
        self._worker, self._end_process = worker, end_process
        self._key = worker.get_current_task() if worker is not None else None
        self._done = threading.Event()
        self.folder: Path | None = None  # the case's temporary folder, removed before the process ends
        self._timer = None
        if timeout_s is not None and worker is not None and getattr(worker, "nanny", None):
            self._timer = threading.Timer(hung_after_s(timeout_s), self._fire)
            self._timer.daemon = True

    def __enter__(self) -> "HungCaseWatchdog":
        if self._timer is not None:
            self._timer.start()
        return self

    def __exit__(self, *exc) -> None:
        self._done.set()
        if self._timer is not None:
            self._timer.cancel()

    def _fire(self) -> None:
        if self._done.is_set():
            return
        self._worker.log_event(HUNG_EVENT, {"case": self.case_id, "key": str(self._key),
                                            "reason": hung_reason(self.timeout_s)})
        time.sleep(EVENT_DELIVERY_S)
        if not self._done.is_set():  # it may have returned after all, while the event went out
            if self.folder is not None:
                shutil.rmtree(self.folder, ignore_errors=True)
            remove_extractions_of_this_process()  # the hung FMU's too: its open files go with the process
            self._end_process(EXIT_HUNG)


def _this_dask_worker():
    """The Dask worker running this task, or None outside one."""
    try:
        from distributed import get_worker

        return get_worker()
    except (ImportError, ValueError):
        return None


def run_case(task: CaseTask) -> CaseResult:
    """Run one case in this process; never raises for what the case does."""
    start = time.perf_counter()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    dask_worker = _this_dask_worker()
    watchdog = HungCaseWatchdog(task.case_id, task.timeout_s, dask_worker)
    with _ONE_CASE, watchdog, tempfile.TemporaryDirectory(prefix=f"sqs-cosim-case-{task.case_id}-") as tmp:
        watchdog.folder = Path(tmp)
        if dask_worker is not None:  # after the lock: this case, not one waiting for it, is the one running
            dask_worker.log_event(STARTED_EVENT, {"case": task.case_id, "key": str(dask_worker.get_current_task()),
                                                  "worker": dask_worker.address})
        out_dir = Path(tmp) / "run"
        try:
            summary = _run(task, out_dir)
            figures = {name: summary.get(name) for name in FIGURES}
        except SqsCosimError as exc:
            figures = failed_figures(str(exc))
        except Exception as exc:  # a bug must not take the other cases down; the reason names it
            figures = failed_figures(f"{type(exc).__name__}: {exc}")
        folder = _zip_folder(out_dir) if task.keep and out_dir.is_dir() else None
    return CaseResult(task.case_id, figures, folder, worker, time.perf_counter() - start)


def worker_identity() -> dict[str, str]:
    """What a worker runs (sweep.json, and the client's check that every worker matches it)."""
    import platform

    import distributed
    import fmpy
    import numpy

    from .. import __version__

    return {"sqs_cosim": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "fmpy": fmpy.__version__, "distributed": distributed.__version__, "host": socket.gethostname()}
