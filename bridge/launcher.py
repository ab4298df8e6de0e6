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
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..cosim.summary import write_summary
from ..errors import ConfigError

START_TIMEOUT_S = 60.0
GRACE_S = 5.0
POLL_S = 0.05
PLANT_FINISH_S = 30.0  # after the controller's clean exit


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
    def __init__(self, name: str, argv: list[str], log: Path):
        self.name = name
        self.log = log
        self._log_file = open(log, "wb")
        self.process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=self._log_file,
                                        stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)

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


def _side_args(args) -> list[str]:
    argv = []
    if args.config is not None:
        argv += ["--config", str(args.config)]
    if args.duration is not None:
        argv += ["--duration", repr(float(args.duration))]
    if getattr(args, "signing_key_file", None):
        argv += ["--signing-key-file", str(Path(args.signing_key_file).resolve())]
    return argv


def launch(args) -> int:
    """Run both sides; the exit status of `sqs-cosim run`."""
    from ..commands.hil import load_run_experiment, plant_options
    from ..controller.design import Design
    from ..tracking_run import make_design

    if getattr(args, "fmu", None) is not None or getattr(args, "mapping", None) is not None:
        raise ConfigError("--fmu and --mapping work with --in-process only; the MAVLink plant runs our FMU")
    experiment = load_run_experiment(args)  # errors in the config stop us before any process starts
    plant_options(args)  # validates the flags the same way the plant will
    out: Path = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("summary.json", "result.csv", "controller.json"):
        (out / stale).unlink(missing_ok=True)
    design = Design.load(args.design) if args.design else make_design(experiment)
    design_path = out / "design.npz"
    design.save(design_path)

    python = [sys.executable, "-m", "sqs_cosim"]
    common = _side_args(args) + ["--design", str(design_path)]
    work = Path(tempfile.mkdtemp(prefix="sqs-cosim-launch-"))
    port_file = work / "plant.port"
    plant_argv = python + ["plant", "--link", "udp:127.0.0.1:0", "--port-file", str(port_file),
                           "--out", str(out), "--no-plots"] + common
    for flag, value in (("--timeout-ms", args.timeout_ms), ("--loss-s", args.loss_s),
                        ("--retry-ms", args.retry_ms), ("--max-retries", args.max_retries),
                        ("--gcs", args.gcs), ("--gcs-rate-hz", args.gcs_rate_hz), ("--tlog", args.tlog)):
        if value is not None:
            plant_argv += [flag, str(Path(value).resolve()) if flag == "--tlog" else str(value)]
    if args.realtime is not None:
        plant_argv += ["--realtime", repr(float(args.realtime))]

    children: dict[str, Child] = {}
    died = None  # (side, why)
    interrupted = ""
    def on_sigterm(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        children["plant"] = plant = Child("plant", plant_argv, out / "plant.log")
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
            controller_argv = python + ["controller", "--link", f"udpout:{host}:{port}",
                                        "--report", str(out / "controller.json")] + common
            if args.realtime is not None:
                controller_argv.append("--realtime")
            children["controller"] = controller = Child("controller", controller_argv, out / "controller.log")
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
        for leftover in work.iterdir():
            leftover.unlink()
        work.rmdir()
    return _finish(args, experiment, out, codes, died, interrupted)


def _finish(args, experiment, out: Path, codes: dict, died, interrupted: str) -> int:
    summary_path = out / "summary.json"
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        summary = {"mode": "mavlink-realtime" if args.realtime is not None else "mavlink-lockstep", "complete": False,
                   "reason": "the plant wrote no summary"}
    report = out / "controller.json"
    if report.exists():
        try:
            controller = json.loads(report.read_text(encoding="utf-8"))
            if "theta_hat_final" in controller:
                summary["theta_hat_final"] = controller.pop("theta_hat_final")
            summary.setdefault("link", {})["controller"] = controller
        except ValueError:
            pass
        report.unlink()
    summary["processes"] = {side: {"exit": code} for side, code in codes.items()}
    if died is not None:
        side, why = died
        summary["complete"] = False
        summary["reason"] = f"{side} process died ({why})"
        summary["processes"][side]["died"] = why
    elif interrupted:
        summary["complete"] = False
        summary["reason"] = interrupted
    write_summary(summary_path, summary)

    result = out / "result.csv"
    if not args.no_plots and result.exists() and summary.get("steps"):
        from ..plots import plot_run

        plot_run(result, out, title=f"{experiment.name}: {summary['mode']}")
    if summary.get("steps") is not None and "sim_time_s" in summary:
        print(f"{summary['mode']} run of {experiment.name}: {summary['steps']} steps, "
              f"{summary['sim_time_s']:g} s simulated in {summary['wall_time_s']:.2f} s "
              f"(real-time factor {summary['real_time_factor']:.1f}); results in {args.out}")
    if not summary.get("complete"):
        print(f"sqs-cosim: error: run incomplete: {summary.get('reason')}; the steps up to then are in "
              f"{args.out / 'result.csv'}", file=sys.stderr)
        return 1
    return 0


__all__ = ["launch", "ConfigError"]
