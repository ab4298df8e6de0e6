"""Helpers of the MAVLink tests: the two sides as processes (always cleaned up), and a
loopback relay between them that loses, duplicates, reorders, delays and injects datagrams.
Everything binds 127.0.0.1 only and is bounded in time."""

from __future__ import annotations

import contextlib
import heapq
import json
import os
import random
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from sqs_cosim.plots import read_result

PYTHON = [sys.executable, "-m", "sqs_cosim"]
TRAJECTORY_COLUMNS = None  # every column of result.csv but theta_hat_norm (float32 over the link)


class Processes:
    """Started processes, each killed (with its group) at `close` if still alive."""

    def __init__(self):
        self.started: list[subprocess.Popen] = []

    def start(self, argv, log: Path, **kwargs) -> subprocess.Popen:
        handle = open(log, "wb")
        process = subprocess.Popen(argv, stdout=handle, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   **kwargs)
        handle.close()
        self.started.append(process)
        return process

    def close(self) -> None:
        for process in self.started:
            if process.poll() is None:
                try:
                    process.send_signal(signal.SIGCONT)
                    process.kill()
                except ProcessLookupError:
                    pass
            process.wait(10)


def wait_for_file(path: Path, timeout_s: float, process: subprocess.Popen | None = None) -> str:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        if process is not None and process.poll() is not None:
            raise AssertionError(f"process exited ({process.returncode}) before writing {path}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{path} did not appear within {timeout_s} s")
        time.sleep(0.02)
    return path.read_text().strip()


def result_rows(csv: Path) -> int:
    """Rows written so far to a result.csv (0 before it exists)."""
    return csv.read_text().count("\n") - 1 if csv.exists() else 0


def writer_of(pid: int, timeout_s: float = 60.0) -> int:
    """The pid of the result writer process that `pid` started."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for child in children_of(pid):
            try:
                cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            except OSError:  # gone meanwhile
                continue
            if b"sqs_cosim.cosim.csv_writer" in cmdline:
                return child
        time.sleep(0.05)
    raise AssertionError(f"no result writer under {pid}")


@contextlib.contextmanager
def launched_run(out: Path, *args: str):
    """`sqs-cosim run ARGS --no-plots --out OUT` as a launcher process: yields (launcher, the
    pids of its plant and controller) once both run. If the test leaves with the launcher
    still running, its children are resumed (one may be SIGSTOPped) and it is killed."""
    launcher = subprocess.Popen(PYTHON + ["run", *args, "--no-plots", "--out", str(out)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pids: dict[str, int] = {}
    try:
        pids.update(json.loads(wait_for_file(out / "processes.json", 60, launcher)))
        yield launcher, pids
    finally:
        if launcher.poll() is None:
            for pid in pids.values():
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGCONT)
            launcher.kill()
            launcher.wait()


def start_plant(procs: Processes, out: Path, *extra: str) -> tuple[subprocess.Popen, int]:
    out.mkdir(parents=True, exist_ok=True)
    port_file = out.parent / f"{out.name}.port"
    plant = procs.start(PYTHON + ["plant", "--link", "udp:127.0.0.1:0", "--port-file", str(port_file),
                                  "--out", str(out), "--no-plots", "--connect-timeout-s", "30", *extra], out.parent / f"{out.name}.plant.log")
    port = int(wait_for_file(port_file, 60, plant).rsplit(":", 1)[1])
    return plant, port


def start_controller(procs: Processes, port: int, log: Path, *extra: str) -> subprocess.Popen:
    return procs.start(PYTHON + ["controller", "--link", f"udpout:127.0.0.1:{port}", *extra], log)


def assert_same_trajectory(a_csv: Path, b_csv: Path) -> None:
    """Bit-identical in every column but theta_hat_norm, which the link carries as float32."""
    a, b = read_result(a_csv), read_result(b_csv)
    assert list(a) == list(b)
    assert len(a["time"]) == len(b["time"]) > 0
    for name in a:
        if name == "theta_hat_norm":
            np.testing.assert_allclose(b[name], a[name], rtol=1e-6, atol=1e-12)
        else:
            assert np.array_equal(a[name], b[name]), f"column {name} differs"


class Relay:
    """plant (udp:127.0.0.1:P) <- socket A | relay | socket B <- controller (udpout:127.0.0.1:B).

    Faults are drawn from a seeded RNG per datagram: drop, duplicate, hold back one datagram
    and release it after the next (reorder), delay by up to max_delay_s.
    """

    def __init__(self, plant_port: int, drop=0.0, duplicate=0.0, reorder=0.0, delay=0.0, max_delay_s=0.004,
                 seed=1):
        self.plant = ("127.0.0.1", plant_port)
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.a.bind(("127.0.0.1", 0))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.b.bind(("127.0.0.1", 0))
        self.port = self.b.getsockname()[1]
        self.controller = None
        self.rates = dict(drop=drop, duplicate=duplicate, reorder=reorder, delay=delay)
        self.max_delay_s = max_delay_s
        self.rng = random.Random(seed)
        self.counts = dict(forwarded=0, dropped=0, duplicated=0, reordered=0, delayed=0, injected=0)
        self._held = {"to_plant": None, "to_controller": None}
        self._queue: list = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _send(self, direction: str, data: bytes) -> None:
        if direction == "to_plant":
            self.a.sendto(data, self.plant)
        elif self.controller is not None:
            self.b.sendto(data, self.controller)

    def _fault(self, direction: str, data: bytes) -> None:
        r = self.rng.random
        if r() < self.rates["drop"]:
            self.counts["dropped"] += 1
            return
        copies = 2 if r() < self.rates["duplicate"] else 1
        self.counts["duplicated"] += copies - 1
        for _ in range(copies):
            if r() < self.rates["delay"]:
                self.counts["delayed"] += 1
                heapq.heappush(self._queue, (time.monotonic() + r() * self.max_delay_s, id(data), direction, data))
                continue
            held = self._held[direction]
            if held is None and r() < self.rates["reorder"]:
                self._held[direction] = data
                self.counts["reordered"] += 1
                continue
            self._send(direction, data)
            self.counts["forwarded"] += 1
            if held is not None:
                self._held[direction] = None
                self._send(direction, held)

    def inject(self, direction: str, data: bytes) -> None:
        """Send data as if it came along the path ('to_plant' or 'to_controller')."""
        with self._lock:
            self._send(direction, data)
            self.counts["injected"] += 1

    def _run(self) -> None:
        while not self._stop.is_set():
            timeout = 0.05
            if self._queue:
                timeout = max(0.0, min(timeout, self._queue[0][0] - time.monotonic()))
            readable, _, _ = select.select([self.a, self.b], [], [], timeout)
            with self._lock:
                for sock in readable:
                    data, source = sock.recvfrom(65536)
                    if sock is self.b:
                        self.controller = source
                        self._fault("to_plant", data)
                    else:
                        self._fault("to_controller", data)
                now = time.monotonic()
                while self._queue and self._queue[0][0] <= now:
                    _, _, direction, data = heapq.heappop(self._queue)
                    self._send(direction, data)
                    self.counts["forwarded"] += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.a.close()
        self.b.close()


def port_is_free(port: int) -> bool:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        probe.close()


def children_of(pid: int) -> list[int]:
    """Live processes whose parent is pid (from /proc)."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as handle:
                    fields = handle.read().rsplit(")", 1)[1].split()
                if int(fields[1]) == pid and fields[0] != "Z":
                    found.append(int(entry))
            except OSError:
                pass
    return found


def frame(msg, system_id, component_id, mav1=False, key=None, timestamp=None, link_id=0) -> bytes:
    """msg packed by pymavlink as (system_id, component_id) would send it: MAVLink 1 or 2,
    signed with `key` at `timestamp` (10 us units since 2015) on `link_id` if a key is given."""
    mav = mavlink2.MAVLink(None, system_id, component_id)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = timestamp
    return msg.pack(mav, force_mavlink1=mav1)


def in_process_reference(tmp_path_factory, duration: str) -> Path:
    """The results folder of the in-process run that MAVLink runs of `duration` s must reproduce."""
    from sqs_cosim.cli import main

    out = tmp_path_factory.mktemp("reference") / "in_process"
    assert main(["run", "--in-process", "--duration", duration, "--no-plots", "--out", str(out)]) == 0
    return out
