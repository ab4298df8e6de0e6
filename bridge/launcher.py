"""`sqs-cosim run` (MAVLink): the plant and the controller as two processes on loopback.

Ports are never guessed: the plant binds udp:127.0.0.1:0, the kernel picks a free port,
the plant writes it to a file, and only then is the controller started, pointed at it.
Both children die with the launcher (PR_SET_PDEATHSIG) and are stopped by it on any exit,
so no process outlives the run and no port stays bound. If one side dies, the other is
stopped, the partial results stay, summary.json says which side died and why, and the
exit status is 1.

Results: ONE folder: the plant's result.csv, summary.json (with the controller's link
figures merged in under link.controller, and the exit of each process under processes),
design.npz, plots, and plant.log / controller.log with what each side printed.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ..controller.offline_design import Design
from ..cpu_affinity import AUTO, allowed_cpus, check_cpu, choose_loop_cpu, format_cpus
from ..errors import ConfigError
from ..experiment import Experiment
from ..output_paths import check_output_file, check_output_folder, make_output_folder
from ..run_setup import check_design, check_plant, check_system, make_design
from .launch_summary import merge_results
from .options import StationOptions, VehicleOptions
from .signing import STDIN, load_key, new_key
from .transport import parse_endpoint

START_TIMEOUT_S = 60.0
GRACE_S = 5.0
POLL_S = 0.05
PLANT_FINISH_S = 30.0  # after the controller's clean exit
PORT_FILE_NAME = ".plant.port"  # the plant writes the port it bound here


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _how_it_ended(code: int, log: Path) -> str:
    if code < 0:
        return f"killed by {signal.Signals(-code).name}"
    last = ""
    try:
        lines = [line.strip() for line in log.read_text(encoding="utf-8", errors="replace").splitlines()]
        last = next((line for line in reversed(lines) if line), "")
    except OSError:
        pass
    return f"exit status {code}" + (f": {last}" if last else "")


class Child:
    def __init__(self, name: str, argv: list[str], log: Path, stdin_line: bytes | None = None):
        """stdin_line: one line handed to the child on its standard input (the run's key), then closed."""
        self.name = name
        self.log = log
        self._log_file = open(log, "wb")
        self.process = subprocess.Popen(argv, stdin=subprocess.DEVNULL if stdin_line is None else subprocess.PIPE,
                                        stdout=self._log_file, stderr=subprocess.STDOUT,
                                        preexec_fn=_die_with_parent)
        if stdin_line is not None:
            try:
                self.process.stdin.write(stdin_line + b"\n")
                self.process.stdin.close()
            except BrokenPipeError:  # the child died at once; its exit says why
                pass

    @property
    def pid(self) -> int:
        return self.process.pid

    def poll(self):
        return self.process.poll()

    def stop(self, grace_s: float = GRACE_S) -> int:
        """SIGTERM (and SIGCONT, should it be stopped), then SIGKILL after grace_s."""
        if self.process.poll() is None:
            try:
                self.process.send_signal(signal.SIGTERM)
                self.process.send_signal(signal.SIGCONT)
            except ProcessLookupError:
                pass
            try:
                self.process.wait(grace_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log_file.close()
        return self.process.returncode


def _finishes(child: "Child", timeout_s: float) -> bool:
    """True when the child exits within timeout_s."""
    try:
        child.process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return False
    return True


@dataclasses.dataclass(frozen=True)
class LaunchOptions:
    """What `sqs-cosim run` (MAVLink) passes on to its two children."""

    out_dir: Path
    vehicle: VehicleOptions = VehicleOptions()
    experiment_file: Path | None = None  # None: the packaged default
    duration_s: float | None = None      # overrides the experiment's duration_s
    design_file: Path | None = None      # None: design now, once, for both sides
    fmu: Path | None = None              # a third-party plant FMU (default: ours)
    ssp: Path | None = None              # or an SSP system of FMUs as the plant
    mapping: Path | None = None          # its mapping file (default: the built-in mapping)
    tlog: Path | None = None
    signing_key_file: Path | None = None  # None: a fresh random key for this run, unless not signing
    signing: bool = True                  # False: an unsigned link (--no-signing)
    plots: bool = True
    station: StationOptions | None = None  # the controller's, with vehicle.autopilot "ardusub"
    cpu: int | str | None = AUTO          # the plant's and the controller's CPU: AUTO, a number, None: unpinned


def _absolute(path) -> str:
    return str(Path(path).resolve())


def _common_argv(options: LaunchOptions, design_path: Path) -> list[str]:
    """The flags both children get: the same experiment, design and key."""
    argv = ["--design", str(design_path)]
    if options.experiment_file is not None:
        argv += ["--config", _absolute(options.experiment_file)]
    if options.duration_s is not None:
        argv += ["--duration", repr(float(options.duration_s))]
    if options.signing_key_file is not None:
        argv += ["--signing-key-file", _absolute(options.signing_key_file)]
    elif options.signing:
        argv += ["--signing-key-file", STDIN]  # the run's own key, on each child's stdin
    if options.vehicle.realtime:
        argv += ["--realtime", repr(float(options.vehicle.realtime_factor))]
    if options.vehicle.autopilot != "generic":
        argv += ["--autopilot", options.vehicle.autopilot]
    return argv


ARDUSUB_PARAMS_NAME = "ardusub_params.toml"  # the emulated vehicle's setup for the run, in its folder


def _ardusub_params(options: LaunchOptions, out: Path) -> Path | None:
    """The emulated ArduSub's parameter file for the run: the user's, and for rc_passthrough
    SERVO1..8_FUNCTION = RCIN9..16 unless the user's file sets them (the setup a user makes
    on a real vehicle before passthrough)."""
    from ..tomlfile import read_toml
    from .ardusub.constants import servo_rcin

    user = options.vehicle.ardusub_params
    if options.station is None or options.station.input != "rc_passthrough":
        return Path(user) if user else None
    data = read_toml(user, "ArduSub parameter file") if user else {}
    params = {f"SERVO{n}_FUNCTION": servo_rcin(8 + n) for n in range(1, 9)} | dict(data.get("params") or {})
    lines = ["# written by sqs-cosim run --ardusub-input rc_passthrough: outputs 1..8 follow RCIN9..RCIN16",
             "[params]"] + [f"{name} = {value!r}" for name, value in params.items()]
    emulation = data.get("emulation") or {}
    if emulation:
        lines += ["", "[emulation]"] + [f"{key} = {'true' if value else 'false'}" for key, value in emulation.items()]
    path = out / ARDUSUB_PARAMS_NAME
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _plant_argv(options: LaunchOptions, port_file: Path) -> list[str]:
    vehicle = options.vehicle
    argv = ["plant", "--link", "udp:127.0.0.1:0", "--port-file", str(port_file), "--out", str(options.out_dir),
            "--no-plots", "--retry-ms", repr(vehicle.retry_ms), "--max-retries", str(vehicle.max_retries),
            "--loss-s", repr(vehicle.loss_s), "--gcs-rate-hz", repr(vehicle.gcs_rate_hz)]
    for flag, value in (("--timeout-ms", vehicle.timeout_ms), ("--gcs", vehicle.gcs)):
        if value is not None:
            argv += [flag, str(value)]
    for flag, path in (("--tlog", options.tlog), ("--fmu", options.fmu), ("--ssp", options.ssp),
                       ("--mapping", options.mapping)):
        if path is not None:
            argv += [flag, _absolute(path)]
    if vehicle.origin is not None:
        argv += ["--origin", ",".join(repr(float(v)) for v in vehicle.origin)]
    return argv


def _controller_argv(options: LaunchOptions) -> list[str]:
    station = options.station
    if options.vehicle.autopilot != "ardusub" or station is None:
        return []
    return ["--ardusub-input", station.input, "--ardusub-gain", repr(station.gain),
            "--ardusub-stale-ms", repr(station.stale_ms)]


def _loop_cpu(options: LaunchOptions, allowed: frozenset[int] | None) -> int | None:
    """The CPU the plant and the controller share (`sqs_cosim.cpu_affinity`), None: unpinned.
    AUTO pins only where it helps: a generic lockstep run (the two sides take turns) on a
    machine with CPUs to spare for the result writer. `allowed`: this process's CPUs."""
    if options.cpu is None:
        return None
    if options.cpu != AUTO:
        check_cpu(options.cpu, allowed)
        return options.cpu
    lockstep = options.vehicle.autopilot == "generic" and not options.vehicle.realtime
    if not lockstep or allowed is None or len(allowed) < 2:
        return None
    return choose_loop_cpu(allowed)


def _placement(loop_cpu: int | None, allowed: frozenset[int] | None) -> dict[str, Any]:
    """summary.json's cpu_affinity: where the processes were allowed to run."""
    if loop_cpu is None:
        return {"plant_and_controller": None, "result_writer": None}
    writer = (allowed or frozenset()) - {loop_cpu}
    return {"plant_and_controller": loop_cpu, "result_writer": format_cpus(writer) if writer else None}


def launch(experiment: Experiment, options: LaunchOptions, mapping=None) -> dict[str, Any]:
    """Run both sides into options.out_dir; the summary (also in summary.json). `experiment`
    is the one the children will load from options (loaded here to check it first);
    `mapping` is the loaded options.mapping, checked against options.fmu here."""
    check_output_folder(options.out_dir)  # errors stop us before any process starts
    if options.tlog is not None:
        check_output_file(options.tlog, "--tlog")
    if options.signing_key_file is not None:
        load_key(options.signing_key_file)
    if options.vehicle.gcs is not None:
        parse_endpoint(options.vehicle.gcs)
    if options.vehicle.autopilot == "ardusub":
        if options.vehicle.gcs is not None:
            raise ConfigError("--gcs is the generic profile's stream; the emulated ArduSub serves ground stations on "
                              "its own link (route it with MAVProxy: docs/ardusub.md)")
        if experiment.vehicle().ardusub is None:
            raise ConfigError("the experiment's vehicle file has no [ardusub] table: ArduSub's motor numbering on it "
                              "is unknown (docs/ardusub.md)")
        if options.vehicle.ardusub_params is not None:
            from .ardusub.params import load_parameters
            load_parameters(experiment.vehicle().ardusub, options.vehicle.ardusub_params)
    if options.fmu is not None:
        check_plant(options.fmu, mapping)
    if options.ssp is not None:
        check_system(options.ssp, mapping)
    allowed = allowed_cpus()
    loop_cpu = _loop_cpu(options, allowed)
    out = options.out_dir.resolve()
    options = dataclasses.replace(options, out_dir=out)
    if options.design_file:
        design = Design.load(options.design_file)
        check_design(experiment, design)
    else:
        design = make_design(experiment)
    make_output_folder(out)
    for stale in ("summary.json", "result.csv", "controller.json"):
        (out / stale).unlink(missing_ok=True)
    design_path = out / "design.npz"
    design.save(design_path)

    python = [sys.executable, "-m", "sqs_cosim"]
    common = _common_argv(options, design_path)
    if loop_cpu is not None:
        common += ["--cpu", str(loop_cpu)]
    # Inside the results folder, so that nothing outside it outlives a run (even a SIGKILLed one).
    port_file = out / PORT_FILE_NAME
    port_file.unlink(missing_ok=True)
    plant_argv = python + _plant_argv(options, port_file) + common
    if options.vehicle.autopilot == "ardusub":
        params_file = _ardusub_params(options, out)
        if params_file is not None:
            plant_argv += ["--ardusub-params", _absolute(params_file)]
    # A fresh key per run, handed to both children on their stdin: never on disk or in argv.
    key_line = new_key().hex().encode() if options.signing and options.signing_key_file is None else None

    children: dict[str, Child] = {}
    died = None  # (side, why)
    interrupted = ""
    def on_sigterm(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        children["plant"] = plant = Child("plant", plant_argv, out / "plant.log", key_line)
        deadline = time.monotonic() + START_TIMEOUT_S
        while not port_file.exists():
            if plant.poll() is not None:
                died = ("plant", _how_it_ended(plant.poll(), plant.log))
                break
            if time.monotonic() > deadline:
                died = ("plant", f"did not open its link within {START_TIMEOUT_S:g} s")
                break
            time.sleep(0.02)
        if died is None:
            host, port = port_file.read_text().split()[0].rsplit(":", 1)
            port_file.unlink()
            controller_argv = python + ["controller", "--link", f"udpout:{host}:{port}",
                                        "--report", str(out / "controller.json")] + common + _controller_argv(options)
            children["controller"] = controller = Child("controller", controller_argv, out / "controller.log",
                                                        key_line)
            (out / "processes.json").write_text(json.dumps(
                {name: child.pid for name, child in children.items()}) + "\n", encoding="utf-8")
            while True:
                code = plant.poll()
                if code is not None:
                    if code != 0 and code != 1:
                        died = ("plant", _how_it_ended(code, plant.log))
                    break
                code = controller.poll()
                if code is not None:
                    # A controller that exits cleanly has seen the vehicle end the run; the
                    # plant may still be writing its results, so give it time to finish.
                    if code == 0 and _finishes(plant, PLANT_FINISH_S):
                        continue
                    died = ("controller", _how_it_ended(code, controller.log))
                    break
                time.sleep(POLL_S)
    except KeyboardInterrupt:
        interrupted = "interrupted (launcher stopped by a signal)"
    finally:
        signal.signal(signal.SIGTERM, previous)
        codes = {}
        if "plant" in children:  # the plant first: it flushes results and tells the controller
            codes["plant"] = children["plant"].stop(30.0)
        if "controller" in children:
            # After a plant that ended the run, the controller leaves by itself on the
            # plant's final heartbeat: let it, before stopping it.
            if "plant" in codes and codes["plant"] in (0, 1):
                _finishes(children["controller"], GRACE_S)
            codes["controller"] = children["controller"].stop()
        port_file.unlink(missing_ok=True)
        port_file.with_name(port_file.name + ".tmp").unlink(missing_ok=True)
    summary = _merge_results(options, out, codes, died, interrupted, _placement(loop_cpu, allowed))
    if options.plots and summary.get("steps") and (out / "result.csv").exists():
        from ..plots import plot_run

        plot_run(out / "result.csv", out, title=f"{experiment.name}: {summary['mode']}")
    return summary


def _merge_results(options: LaunchOptions, out: Path, codes: dict, died, interrupted: str,
                   placement: dict[str, Any]) -> dict[str, Any]:
    """summary.json with the controller's report and each process's exit merged in (`launch_summary`)."""
    return merge_results(out / "summary.json", out / "controller.json", _mode_name(options), codes, died,
                         interrupted, placement)


def _mode_name(options: LaunchOptions) -> str:
    """summary.json's mode when the plant wrote none."""
    if options.vehicle.autopilot == "ardusub":
        return f"ardusub-{options.station.input}" if options.station is not None else "ardusub"
    return "mavlink-realtime" if options.vehicle.realtime else "mavlink-lockstep"
