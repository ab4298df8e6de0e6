"""python -m bench link: the cost of one MAVLink lockstep step between two processes
(state out as ODOMETRY, setpoint back as HIL_ACTUATOR_CONTROLS, one plant FMU step),
against a raw pymavlink ping-pong of the same two messages between two processes (raw
UDP sockets, the dialect's packer and `parse_buffer`), and against the wire alone (raw UDP
datagrams of the lockstep's sizes, no MAVLink at all; once more with both ends on one CPU, as
`sqs-cosim run` places a lockstep run's two sides), in the same run, alternating.

The lockstep side is the bridge's own path: `VehicleLink` + `LockstepControllerProxy` in this
process with the plant FMU, `ControllerLink` in a child process answering with a constant
command (the SQS law itself is `python -m bench controller`'s business). Then the real-time
factor of a full `sqs-cosim run` (MAVLink lockstep, SQS controller, result.csv) at 100 Hz.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from .timing import cpu_argument, on_cpu, report

TARGET_RATIO = 1.5
_COVARIANCE = [math.nan] + [0.0] * 20


# -- the baseline: raw pymavlink ping-pong ------------------------------------------

def _raw_echo(port: int) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    mav, parser = mavlink2.MAVLink(None, 1, 191), mavlink2.MAVLink(None)
    sock.sendto(b"hello", ("127.0.0.1", port))
    controls = [0.1] * 16
    while True:
        data, peer = sock.recvfrom(4096)
        if data == b"bye":
            return
        for msg in parser.parse_buffer(data) or []:
            sock.sendto(mavlink2.MAVLink_hil_actuator_controls_message(msg.time_usec, controls, 0, 1).pack(mav), peer)


class RawPingPong:
    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.child = subprocess.Popen([sys.executable, "-m", "bench.link", "raw-echo", str(self.sock.getsockname()[1])])
        self.sock.settimeout(30)
        _, self.peer = self.sock.recvfrom(100)
        self.mav, self.parser = mavlink2.MAVLink(None, 1, 1), mavlink2.MAVLink(None)
        self.k = 0

    def __call__(self, steps: int) -> None:
        sock, mav, parser, peer = self.sock, self.mav, self.parser, self.peer
        for _ in range(steps):
            self.k += 1
            sock.sendto(mavlink2.MAVLink_odometry_message(
                self.k, 1, 12, 1.0, 2.0, 3.0, [1.0, 0.0, 0.0, 0.0], 0.1, 0.2, 0.3, 0.0, 0.0, 0.0,
                _COVARIANCE, _COVARIANCE, 0, 8, 100).pack(mav), peer)
            while not parser.parse_buffer(sock.recvfrom(4096)[0]):
                pass

    def close(self) -> None:
        self.sock.sendto(b"bye", self.peer)
        self.child.wait(10)
        self.sock.close()


# -- the floor: raw UDP datagrams of the lockstep sizes ------------------------------

def lockstep_datagram_sizes(signed: bool = False) -> tuple[int, int]:
    """(state datagram, answer datagram) in bytes, as the bridge sends them (signed: 13 bytes
    more a frame): one ODOMETRY frame; DEBUG_FLOAT_ARRAY + HIL_ACTUATOR_CONTROLS in one datagram."""
    from sqs_cosim.bridge import messages
    from sqs_cosim.bridge.fastpath import Packer
    from sqs_cosim.bridge.signing import Signer, new_key
    from sqs_cosim.cosim.state_codec import encode_state

    state = encode_state(10_000, [1.0, 2.0, 3.0], [0.9, 0.1, 0.2, 0.3], [0.1] * 6)
    signer = (lambda link_id: Signer(new_key(), link_id)) if signed else (lambda link_id: None)
    vehicle, controller = Packer(1, 1, signer(0)), Packer(1, 191, signer(1))
    answer = controller.pack(messages.diagnostics(10_000, 0, [0.1] * 18)) + controller.pack(
        messages.actuator_controls(10_000, [0.1] * 8, True))
    return len(vehicle.pack(messages.odometry(state))), len(answer)


def _udp_echo(port: int, answer_bytes: int, cpu: int | None) -> None:
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.sendto(b"hello", ("127.0.0.1", port))
    answer = bytes(answer_bytes)
    while True:
        data, peer = sock.recvfrom(4096)
        if data == b"bye":
            return
        sock.sendto(answer, peer)


class RawUdpPingPong:
    """The wire alone: a datagram of the state's size out, one of the answer's size back.
    cpu: both ends on that one CPU (as `sqs-cosim run` places a lockstep run's two sides);
    signed: the sizes of a signed run's datagrams. `bench hil` times its floor with this too."""

    def __init__(self, cpu: int | None = None, signed: bool = False):
        self.cpu = cpu
        state_bytes, answer_bytes = lockstep_datagram_sizes(signed)
        self.state = bytes(state_bytes)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.child = subprocess.Popen([sys.executable, "-m", "bench.link", "udp-echo",
                                       str(self.sock.getsockname()[1]), str(answer_bytes), str(cpu)])
        self.sock.settimeout(30)
        _, self.peer = self.sock.recvfrom(100)

    def __call__(self, steps: int) -> None:
        sock, state, peer = self.sock, self.state, self.peer
        with on_cpu(self.cpu):
            for _ in range(steps):
                sock.sendto(state, peer)
                sock.recvfrom(4096)

    def close(self) -> None:
        self.sock.sendto(b"bye", self.peer)
        self.child.wait(10)
        self.sock.close()


# -- the bridge's lockstep step ------------------------------------------------------

class _ConstantController:
    class _Output:
        commands = [0.1] * 8
        n_saturated = 0
        theta_hat = [0.0] * 18

    def step(self, t_s, eta, nu):
        return self._Output


def _bridge_controller(port: int) -> None:
    from sqs_cosim.bridge.controller_link import ControllerLink
    from sqs_cosim.bridge.link import Link
    from sqs_cosim.bridge.messages import controller_heartbeat
    from sqs_cosim.bridge.transport import open_transport

    link = Link(open_transport(f"udpout:127.0.0.1:{port}"), 1, 191, {(1, 1)}, heartbeat=controller_heartbeat)
    ControllerLink(link, _ConstantController(), period_us=10_000).serve()  # the stamps advance k * 10 ms
    link.close()


class BridgeLockstep:
    def __init__(self):
        from sqs_cosim.bridge.link import Link
        from sqs_cosim.bridge.messages import vehicle_heartbeat
        from sqs_cosim.bridge.options import VehicleOptions
        from sqs_cosim.bridge.transport import open_transport
        from sqs_cosim.bridge.vehicle_link import LockstepControllerProxy, VehicleLink
        from sqs_cosim.experiment import load_experiment
        from sqs_cosim.run_plan import PlantSource
        from sqs_cosim.run_setup import make_plant

        experiment = load_experiment()  # our FMU of the experiment's FMI version, started as a run starts it
        self.plant = make_plant(experiment, PlantSource.ours(experiment.fmi_version))
        link = Link(open_transport("udp:127.0.0.1:0"), 1, 1, {(1, 191)}, heartbeat=vehicle_heartbeat)
        port = link.transport.local_address[1]
        self.child = subprocess.Popen([sys.executable, "-m", "bench.link", "bridge-controller", str(port)])
        self.vehicle = VehicleLink(link)
        self.vehicle.wait_for_controller(60.0)
        self.slave = LockstepControllerProxy(self.vehicle, VehicleOptions.retry_ms, VehicleOptions.max_retries)
        self.k = 0

    def __call__(self, steps: int) -> None:
        plant, slave = self.plant, self.slave
        for _ in range(steps):
            commands = slave.commands(self.k, self.k * 10_000, plant)
            plant.set_commands(commands)
            plant.step(self.k * 0.01, 0.01)
            self.k += 1

    def close(self) -> None:
        self.vehicle.finish()
        self.child.wait(10)
        self.vehicle.link.close()
        self.plant.close()


def full_run_real_time_factor(duration_s: float = 20.0) -> dict:
    out = Path(tempfile.mkdtemp(prefix="bench-link-"))
    try:
        subprocess.run([sys.executable, "-m", "sqs_cosim", "run", "--duration", str(duration_s), "--no-plots",
                        "--out", str(out)], check=True, capture_output=True, timeout=600)
        summary = json.loads((out / "summary.json").read_text())
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return summary


def run(rounds: int, steps: int) -> int:
    from .timing import alternate, started_cases

    steps = min(steps, 2000)
    cpus = os.sched_getaffinity(0)
    builders = [("raw UDP ping-pong (lockstep datagram sizes)", RawUdpPingPong),
                ("raw pymavlink ping-pong (same 2 messages)", RawPingPong),
                ("bridge lockstep step (+ plant FMU step)", BridgeLockstep)]
    if len(cpus) > 1:  # what a wakeup across CPUs costs on this machine
        builders.append((f"raw UDP ping-pong, both on CPU {max(cpus)}", lambda: RawUdpPingPong(max(cpus))))
    with started_cases(builders) as cases:
        figures = alternate(cases, rounds, steps)
    title = f"per step, median of {rounds} rounds of {steps} steps, two processes over UDP loopback"
    ok = report(title, {k: v for k, v in figures.items() if not k.startswith("raw UDP ping-pong")},
                "raw pymavlink ping-pong (same 2 messages)", TARGET_RATIO)
    report("against the wire alone (no target)", figures, "raw UDP ping-pong (lockstep datagram sizes)")
    summary = full_run_real_time_factor()
    per_step = summary["wall_time_s"] / summary["steps"] * 1e6
    print(f"sqs-cosim run (MAVLink lockstep, SQS controller, result.csv), {summary['sim_time_s']:g} s at "
          f"100 Hz: real-time factor {summary['real_time_factor']:.1f} ({per_step:.0f} us/step)")
    return 0 if ok else 1


if __name__ == "__main__":
    if sys.argv[1] == "raw-echo":
        _raw_echo(int(sys.argv[2]))
    elif sys.argv[1] == "udp-echo":
        _udp_echo(int(sys.argv[2]), int(sys.argv[3]), cpu_argument(sys.argv[4]))
    elif sys.argv[1] == "bridge-controller":
        _bridge_controller(int(sys.argv[2]))
