"""The children of a MAVLink run as processes (plant and controller; with ArduSub, SITL between
them): each started with its lines on stdin (its plan, the run's key; none for SITL) and its
output in its log, dying with the launcher (PR_SET_PDEATHSIG), watched, and stopped (SIGTERM,
then SIGKILL after a grace period)."""

from __future__ import annotations

import ctypes
import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ..cosim.summary import write_summary
from .launch_plan import document_line

START_TIMEOUT_S = 60.0
GRACE_S = 5.0
POLL_S = 0.05
PLANT_FINISH_S = 30.0  # after the controller's clean exit
CONTROLLER_REPORT_NAME = "controller.json"  # the controller's report, in the results folder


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
    def __init__(self, name: str, argv: list[str], log: Path, stdin_lines: bytes, env=None, cwd=None):
        """stdin_lines: handed to the child on its standard input (its plan, the run's key), then closed."""
        self.name = name
        self.log = log
        self._log_file = open(log, "wb")
        self.process = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=self._log_file, stderr=subprocess.STDOUT,
                                        preexec_fn=_die_with_parent, env=env, cwd=cwd)
        try:
            self.process.stdin.write(stdin_lines)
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

def interrupt(signum, frame):
    raise KeyboardInterrupt


class Supervision:
    """The two children of one run: started in turn, watched, stopped. `died` names the side
    that died and why; `interrupted` says so when a signal stopped the launcher."""

    def __init__(self, out: Path, key_line: bytes):
        self.out, self.key_line = out, key_line
        self.children: dict[str, Child] = {}
        self.died: tuple[str, str] | None = None
        self.interrupted = ""
        self.codes: dict[str, int] = {}  # each child's exit status, once stopped

    def start(self, side: str, document: dict[str, Any]) -> Child:
        argv = [sys.executable, "-m", "sqs_cosim", side, "--plan", "-"]
        self.children[side] = Child(side, argv, self.out / f"{side}.log", document_line(document) + self.key_line)
        return self.children[side]

    def start_program(self, side: str, argv: list[str], env=None, cwd=None) -> Child:
        """A child that is not sqs-cosim's (ArduSub SITL): its own argv, nothing on its stdin."""
        self.children[side] = Child(side, argv, self.out / f"{side}.log", b"", env=env, cwd=cwd)
        return self.children[side]

    def bound_address(self, child: Child, port_file: Path) -> str | None:
        """HOST:PORT the child bound, once it has written it (None: it died or never did)."""
        deadline = time.monotonic() + START_TIMEOUT_S
        while not port_file.exists():
            if child.poll() is not None:
                self.died = (child.name, _how_it_ended(child.poll(), child.log))
                return None
            if time.monotonic() > deadline:
                self.died = (child.name, f"did not open its link within {START_TIMEOUT_S:g} s")
                return None
            time.sleep(0.02)
        address = port_file.read_text().split()[0]
        port_file.unlink()
        return address

    def watch(self, plant: Child, controller: Child, middle: Child | None = None) -> None:
        """Until the plant exits, or any side dies (`middle`: ArduSub SITL, between the two)."""
        # Atomically: a reader (a test, a user's script) that finds the file finds it whole.
        write_summary(self.out / "processes.json", {name: child.pid for name, child in self.children.items()})
        while True:
            code = plant.poll()
            if code is not None:
                if code != 0 and code != 1:
                    self.died = ("plant", _how_it_ended(code, plant.log))
                return
            if middle is not None and middle.poll() is not None:
                self.died = (middle.name, _how_it_ended(middle.poll(), middle.log))
                return
            code = controller.poll()
            if code is not None:
                # A controller that exits cleanly has seen the vehicle end the run, or stopped it
                # at a limit (exit 1, its report says which); the plant may still be writing its
                # results, so give it time to finish.
                if (code == 0 or code == 1 and self._ended_on_limit()) and _finishes(plant, PLANT_FINISH_S):
                    continue
                self.died = ("controller", _how_it_ended(code, controller.log))
                return
            time.sleep(POLL_S)

    def _ended_on_limit(self) -> bool:
        try:
            return bool(json.loads((self.out / CONTROLLER_REPORT_NAME).read_text(encoding="utf-8")).get("limit"))
        except (OSError, ValueError, AttributeError):
            return False

    def stop(self) -> None:
        """Stop both, the plant first (it flushes results and tells the controller); `codes`."""
        codes = self.codes
        if "plant" in self.children:
            codes["plant"] = self.children["plant"].stop(30.0)
        if "controller" in self.children:
            # After a plant that ended the run, the controller leaves by itself on the
            # plant's final heartbeat: let it, before stopping it.
            if "plant" in codes and codes["plant"] in (0, 1):
                _finishes(self.children["controller"], GRACE_S)
            codes["controller"] = self.children["controller"].stop()
        if "ardusub" in self.children:  # ArduSub SITL runs until stopped, as SITL does
            codes["ardusub"] = self.children["ardusub"].stop()
