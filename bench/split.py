"""python -m bench split: what splitting one run into two processes costs on this machine,
and what the bridge's link code costs without any split: the floor under a two-process lockstep.

The work per 10 ms step is a lockstep run's own: the plant FMU's step and the SQS-adaptive
controller's step, the state (t, eta, nu) handed one way and the eight commands back, with no
result file. Cases, in the same run, alternating:
  - one process: both steps in turn, the numbers handed over in memory;
  - one process with the bridge's two link ends between the steps (signed, over loopback):
    the link code warm, with no process switch and no wait;
  - two processes, both on one CPU (as `sqs-cosim run` places a lockstep run): the plant here,
    the controller in a child, the numbers as raw float64 datagrams over UDP loopback (one
    sendto, one blocking recv, one struct each way: the cheapest exchange Python has);
  - the same two processes left to the scheduler (where they may wake each other across CPUs).

Issue #15 asks the MAVLink lockstep run for at most 2x the in-process run (`bench hil`). What
the cheapest split adds per step, added to the in-process run's figure, is a floor no framing,
signing or policy, compiled or not, can go below; the link case shows what the bridge's own
code adds before any switch.
"""

from __future__ import annotations

import os
import socket
import struct
import subprocess
import sys

from .timing import alternate, cpu_argument, on_cpu, report

STEP_S = 0.01
STATE = struct.Struct("<13d")    # t, eta (6), nu (6)
COMMANDS = struct.Struct("<8d")
STOP = b"stop"
ONE_PROCESS = "one process (plant step + controller step)"
WITH_LINK = "one process + the bridge's link, no switches"
ONE_CPU = "two processes on one CPU, raw UDP"
ANY_CPU = "two processes, scheduler's choice, raw UDP"


def _experiment():
    from sqs_cosim.experiment import load_experiment

    return load_experiment()  # the default experiment, as `sqs-cosim run` loads it


def _controller():
    """The default experiment's SQS-adaptive controller, as `sqs-cosim run` makes it."""
    from sqs_cosim.run_setup import make_controller, make_design

    experiment = _experiment()
    return make_controller(experiment, make_design(experiment)), experiment


def _plant(experiment):
    """Our plant FMU, started as `sqs-cosim run` starts it."""
    from sqs_cosim.plant.build import ensure_plant_fmu
    from sqs_cosim.run_setup import make_plant

    return make_plant(experiment, ensure_plant_fmu(experiment.fmi_version))


class _Steps:
    """The step counter of one case; the controller's design covers the experiment's duration,
    so a case that would run past it says so instead of extrapolating."""

    def __init__(self, duration_s: float):
        self.k = 0
        self.limit = int(duration_s / STEP_S)

    def take(self, steps: int) -> range:
        if self.k + steps > self.limit:
            raise ValueError(f"bench split: {self.k + steps} steps run past the experiment's "
                             f"{self.limit}; use fewer --rounds or --steps")
        first, self.k = self.k, self.k + steps
        return range(first, self.k)


class OneProcess:
    def __init__(self):
        self.controller, experiment = _controller()
        self.plant = _plant(experiment)
        self.steps = _Steps(experiment.duration_s)

    def __call__(self, steps: int) -> None:
        plant, controller = self.plant, self.controller
        for k in self.steps.take(steps):
            t_s = k * STEP_S
            plant.set_commands(controller.step(t_s, plant.eta, plant.nu).commands)
            plant.step(t_s, STEP_S)

    def close(self) -> None:
        self.plant.close()


class OneProcessWithLink:
    """One process, with the bridge's two link ends between the plant and the controller
    (signed, as `sqs-cosim run` by default): every frame packed, signed, sent over loopback,
    received, verified and decoded, and each side's bookkeeping, but no process switch (a
    datagram is in the peer's socket by the time sendto returns, so no receive waits)."""

    def __init__(self):
        from sqs_cosim.bridge import messages
        from sqs_cosim.bridge.controller_link import ControllerLink
        from sqs_cosim.bridge.link import Link
        from sqs_cosim.bridge.signing import new_key
        from sqs_cosim.bridge.transport import open_transport
        from sqs_cosim.bridge.vehicle_link import VehicleLink

        controller, experiment = _controller()
        self.plant = _plant(experiment)
        self.steps = _Steps(experiment.duration_s)
        self._odometry, self._state_from = messages.ODOMETRY, messages.state_from_odometry
        key = new_key()
        vehicle_end = Link(open_transport("udp:127.0.0.1:0"), 1, 1, {(1, 191)}, signing_key=key,
                           heartbeat=messages.vehicle_heartbeat)
        controller_end = Link(open_transport(f"udpout:127.0.0.1:{vehicle_end.transport.local_address[1]}"),
                              1, 191, {(1, 1)}, signing_key=key, link_id=1, heartbeat=messages.controller_heartbeat)
        self.vehicle = VehicleLink(vehicle_end)
        self.controller = ControllerLink(controller_end, controller, period_us=int(STEP_S * 1e6), signed=True)
        controller_end.heartbeat_due()
        self.vehicle.wait_for_controller(5.0)

    def __call__(self, steps: int) -> None:
        plant, vehicle, controller = self.plant, self.vehicle, self.controller
        vehicle_end, controller_end = vehicle.link, controller.link
        for k in self.steps.take(steps):
            t_s, t_us = k * STEP_S, k * int(STEP_S * 1e6)
            vehicle.publish(t_us, plant)
            vehicle_end.heartbeat_due()
            for message, source in controller_end.receive(1.0):
                if message.get_msgId() == self._odometry:
                    controller.answer(self._state_from(message), source)
            controller_end.heartbeat_due()
            commands = None
            for stamp, setpoint, source in vehicle.poll(1.0):
                if stamp == t_us:
                    vehicle.accept(source)
                    vehicle.diagnostics_for(stamp)
                    commands = setpoint
            if commands is None:
                raise RuntimeError(f"bench split: no answer in one process for t = {t_s:g} s")
            plant.set_commands(commands)
            plant.step(t_s, STEP_S)

    def close(self) -> None:
        self.vehicle.link.close()
        self.controller.link.close()
        self.plant.close()


def _serve_controller(port: int, cpu: int | None) -> None:
    """The child: answer each state datagram with the controller's commands."""
    import numpy as np

    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    controller, _ = _controller()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.sendto(b"ready", ("127.0.0.1", port))
    sock.settimeout(60)  # a parent that died without saying stop does not leave this child behind
    unpack, pack = STATE.unpack, COMMANDS.pack
    while True:
        try:
            data, peer = sock.recvfrom(4096)
        except TimeoutError:
            return
        if data == STOP:
            return
        values = np.array(unpack(data))
        sock.sendto(pack(*controller.step(values[0], values[1:7], values[7:13]).commands), peer)


class TwoProcesses:
    """The plant here, the controller in a child; cpu: both on that CPU (None: anywhere)."""

    def __init__(self, cpu: int | None):
        import numpy as np

        self._array = np.array
        self.cpu = cpu
        experiment = _experiment()
        self.plant = _plant(experiment)
        self.steps = _Steps(experiment.duration_s)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.child = subprocess.Popen([sys.executable, "-m", "bench.split", "controller",
                                       str(self.sock.getsockname()[1]), str(cpu)])
        self.sock.settimeout(120)  # the child builds the offline design first
        _, self.peer = self.sock.recvfrom(100)
        self.sock.settimeout(30)

    def __call__(self, steps: int) -> None:
        plant, sock, peer, array = self.plant, self.sock, self.peer, self._array
        pack, unpack = STATE.pack, COMMANDS.unpack
        with on_cpu(self.cpu):
            for k in self.steps.take(steps):
                t_s = k * STEP_S
                sock.sendto(pack(t_s, *plant.eta, *plant.nu), peer)
                plant.set_commands(array(unpack(sock.recv(4096))))
                plant.step(t_s, STEP_S)

    def close(self) -> None:
        self.sock.sendto(STOP, self.peer)
        self.child.wait(10)
        self.sock.close()
        self.plant.close()


def run(rounds: int, steps: int) -> int:
    steps = min(steps, 2000)
    cpus = os.sched_getaffinity(0)
    cases = {ONE_PROCESS: OneProcess(), WITH_LINK: OneProcessWithLink()}
    if len(cpus) > 1:
        cases[ONE_CPU] = TwoProcesses(max(cpus))  # the tie-break of sqs_cosim.cpu_affinity
    cases[ANY_CPU] = TwoProcesses(None)
    try:
        figures = alternate(cases, rounds, steps)
    finally:
        for case in cases.values():
            case.close()
    report(f"bench split: per 10 ms step, median of {rounds} alternating rounds of {steps} steps "
           "(no result file)", figures, ONE_PROCESS)
    work = figures[ONE_PROCESS]
    split = min(v for k, v in figures.items() if k not in (ONE_PROCESS, WITH_LINK))
    print(f"  the bridge's link code, warm and with no switches, adds {figures[WITH_LINK] - work:.1f} us/step")
    print(f"  the cheapest two-process exchange (raw UDP) adds {split - work:.1f} us/step")
    return 0


if __name__ == "__main__":
    if sys.argv[1] == "controller":
        _serve_controller(int(sys.argv[2]), cpu_argument(sys.argv[3]))
