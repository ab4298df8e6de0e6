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
  - the same two processes left to the scheduler (where they may wake each other across CPUs);
  - the same two processes on two CPUs, each spinning on a non-blocking recv instead of
    sleeping in it (no wakeups, no switches, but both CPUs taken);
  - the same two processes on two CPUs, spinning on a page of shared memory instead of a
    socket (no system call at all: what the hardware and the hypervisor cost; x86-64 only,
    where stores become visible in program order).

Issue #15 asks the MAVLink lockstep run for at most 2x the in-process run (`bench hil`). What
a split adds per step, added to the in-process run's figure, is a floor that no framing,
signing or policy, compiled or not, can go below with that way of waiting; the link case
shows what the bridge's own code adds before any switch.
"""

from __future__ import annotations

import mmap
import os
import platform
import select
import socket
import struct
import subprocess
import sys
import tempfile
import time
from typing import Callable

from .timing import alternate, cpu_argument, on_cpu, report, started_cases

STEP_S = 0.01
STATE = struct.Struct("<13d")    # t, eta (6), nu (6)
COMMANDS = struct.Struct("<8d")
STOP = b"stop"
ONE_PROCESS = "one process (plant step + controller step)"
WITH_LINK = "one process + the bridge's link, no switches"
ONE_CPU = "two processes on one CPU, raw UDP"
ANY_CPU = "two processes, scheduler's choice, raw UDP"
SPIN_UDP = "two processes on two CPUs, raw UDP, spinning"
SPIN_SHARED = "two processes on two CPUs, shared page, spinning"
SPIN_FIRST_S = 0.005     # a spinning side spins this long, then sleeps: an idle case takes no CPU
CHILD_PATIENCE_S = 60.0  # a child with nothing to do for this long has lost its parent: it exits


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
    from sqs_cosim.run_plan import PlantSource
    from sqs_cosim.run_setup import make_plant

    return make_plant(experiment, PlantSource.ours(experiment.fmi_version))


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


def _serve_controller(port: int, cpu: int | None, spin: bool) -> None:
    """The child: answer each state datagram with the controller's commands."""
    import numpy as np

    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    controller, _ = _controller()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.sendto(b"ready", ("127.0.0.1", port))
    receive = _spinning_receiver(sock) if spin else _blocking_receiver(sock)
    unpack, pack = STATE.unpack, COMMANDS.pack
    while True:
        try:
            data, peer = receive()
        except TimeoutError:  # a parent that died without saying stop does not leave this child behind
            return
        if data == STOP:
            return
        values = np.array(unpack(data))
        sock.sendto(pack(*controller.step(values[0], values[1:7], values[7:13]).commands), peer)


def _blocking_receiver(sock: socket.socket):
    sock.settimeout(CHILD_PATIENCE_S)
    return lambda: sock.recvfrom(4096)


def _spinning_receiver(sock: socket.socket):
    """recvfrom that spins on the (non-blocking) socket for SPIN_FIRST_S, then waits in select
    (so a case waiting its turn in the rounds costs the others no CPU); TimeoutError after
    CHILD_PATIENCE_S with nothing."""
    sock.setblocking(False)
    recvfrom = sock.recvfrom

    def receive():
        until = time.monotonic() + SPIN_FIRST_S
        while True:
            try:
                return recvfrom(4096)
            except BlockingIOError:
                if time.monotonic() > until and not select.select([sock], [], [], CHILD_PATIENCE_S)[0]:
                    raise TimeoutError("bench split: no state from the parent") from None

    return receive


def _spin_recv(sock: socket.socket) -> bytes:
    """The plant's spinning wait for the answer (its socket non-blocking), bounded in time."""
    recv = sock.recv
    until = time.monotonic() + CHILD_PATIENCE_S
    while True:
        try:
            return recv(4096)
        except BlockingIOError:
            if time.monotonic() > until:
                raise TimeoutError("bench split: the controller child stopped answering") from None


class TwoProcesses:
    """The plant here, the controller in a child, over raw UDP. cpus: (plant's, controller's),
    None for anywhere; spin: both sides spin on non-blocking receives instead of sleeping."""

    def __init__(self, cpus: tuple[int | None, int | None], spin: bool = False):
        import numpy as np

        self._array = np.array
        self.plant_cpu, controller_cpu = cpus
        self.spin = spin
        experiment = _experiment()
        self.plant = _plant(experiment)
        self.steps = _Steps(experiment.duration_s)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.child = subprocess.Popen([sys.executable, "-m", "bench.split", "controller",
                                       str(self.sock.getsockname()[1]), str(controller_cpu), str(spin)])
        self.sock.settimeout(120)  # the child builds the offline design first
        _, self.peer = self.sock.recvfrom(100)
        self.sock.settimeout(30)

    def __call__(self, steps: int) -> None:
        plant, sock, peer, array = self.plant, self.sock, self.peer, self._array
        pack, unpack = STATE.pack, COMMANDS.unpack
        if self.spin:
            sock.setblocking(False)
        receive = (lambda: _spin_recv(sock)) if self.spin else (lambda: sock.recv(4096))
        try:
            with on_cpu(self.plant_cpu):
                for k in self.steps.take(steps):
                    t_s = k * STEP_S
                    sock.sendto(pack(t_s, *plant.eta, *plant.nu), peer)
                    plant.set_commands(array(unpack(receive())))
                    plant.step(t_s, STEP_S)
        finally:
            sock.settimeout(30)

    def close(self) -> None:
        self.sock.sendto(STOP, self.peer)
        self.child.wait(10)
        self.sock.close()
        self.plant.close()


# The shared page: the state's sequence number and values, then the answer's. The sequence
# numbers are read and written as native uint32 items of a memoryview: one aligned store each
# (struct's pack_into zero-fills its bytes first, so a reader could catch a 0 in between).
_STATE_SEQ, _STATE_AT, _ANSWER_SEQ, _ANSWER_AT = 0, 8, 32, 136  # seq: uint32 indexes; values: byte offsets
_READY, _STOP_SEQ = 0xFFFFFFFE, 0xFFFFFFFF
PAGE_BYTES = 4096


def shared_memory_works() -> bool:
    """The spinning protocol relies on stores becoming visible in program order (x86-64)."""
    return platform.machine().lower() in ("x86_64", "amd64")


def _sequence_numbers(page: mmap.mmap) -> memoryview:
    return memoryview(page).cast("I")


def _wait_for_change(seqs: memoryview, index: int, old: int, patience_s: float) -> int:
    """The sequence number `seqs[index]` once it is no longer `old`: spinning SPIN_FIRST_S
    flat out, then in 0.2 ms sleeps (a case waiting its turn takes no CPU); TimeoutError after
    patience_s."""
    spins = 0
    until = time.monotonic() + SPIN_FIRST_S
    while True:
        seq = seqs[index]
        if seq != old:
            return seq
        spins += 1
        if spins & 1023 == 0 and time.monotonic() > until:
            break
    give_up = time.monotonic() + patience_s
    while True:
        seq = seqs[index]
        if seq != old:
            return seq
        if time.monotonic() > give_up:
            raise TimeoutError("bench split: the other side of the shared page stopped")
        time.sleep(0.0002)


def _serve_controller_shared(path: str, cpu: int | None) -> None:
    """The child of the shared-memory case: answer each state written into the page."""
    import numpy as np

    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    controller, _ = _controller()
    with open(path, "r+b") as file:
        page = mmap.mmap(file.fileno(), PAGE_BYTES)
    seqs = _sequence_numbers(page)
    seqs[_ANSWER_SEQ] = _READY
    unpack_from, pack_into = STATE.unpack_from, COMMANDS.pack_into
    seq = 0
    while True:
        try:
            seq = _wait_for_change(seqs, _STATE_SEQ, seq, CHILD_PATIENCE_S)
        except TimeoutError:  # the parent died without saying stop
            return
        if seq == _STOP_SEQ:
            return
        values = np.array(unpack_from(page, _STATE_AT))
        pack_into(page, _ANSWER_AT, *controller.step(values[0], values[1:7], values[7:13]).commands)
        seqs[_ANSWER_SEQ] = seq  # after the values: the plant reads them once it sees this


class SharedMemory:
    """The plant here on `cpus[0]`, the controller in a child on `cpus[1]`, the numbers handed
    over through one shared page, both sides spinning on its sequence numbers."""

    def __init__(self, cpus: tuple[int, int]):
        import numpy as np

        self._array = np.array
        self.plant_cpu, controller_cpu = cpus
        experiment = _experiment()
        self.plant = _plant(experiment)
        self.steps = _Steps(experiment.duration_s)
        folder = "/dev/shm" if os.path.isdir("/dev/shm") else None  # memory, not a disk, behind the page
        self._file = tempfile.NamedTemporaryFile(prefix="bench-split-", dir=folder)
        self._file.write(bytes(PAGE_BYTES))
        self._file.flush()
        self.page = mmap.mmap(self._file.fileno(), PAGE_BYTES)
        self.seqs = _sequence_numbers(self.page)
        self.seq = 0
        self.child = subprocess.Popen([sys.executable, "-m", "bench.split", "controller-shared",
                                       self._file.name, str(controller_cpu)])
        try:
            if _wait_for_change(self.seqs, _ANSWER_SEQ, 0, 120) != _READY:  # it builds the offline design first
                raise RuntimeError("bench split: the shared-memory child did not say ready")
        except BaseException:
            self.child.kill()
            self.child.wait(10)
            self._release()
            raise

    def __call__(self, steps: int) -> None:
        plant, page, seqs, array = self.plant, self.page, self.seqs, self._array
        pack_into, unpack_from = STATE.pack_into, COMMANDS.unpack_from
        with on_cpu(self.plant_cpu):
            for k in self.steps.take(steps):
                t_s = k * STEP_S
                pack_into(page, _STATE_AT, t_s, *plant.eta, *plant.nu)
                answered = seqs[_ANSWER_SEQ]
                self.seq += 1
                seqs[_STATE_SEQ] = self.seq  # after the values, as the child expects
                if _wait_for_change(seqs, _ANSWER_SEQ, answered, CHILD_PATIENCE_S) != self.seq:
                    raise RuntimeError(f"bench split: the shared-memory child answered out of turn at step {k}")
                plant.set_commands(array(unpack_from(page, _ANSWER_AT)))
                plant.step(t_s, STEP_S)

    def close(self) -> None:
        self.seqs[_STATE_SEQ] = _STOP_SEQ
        self.child.wait(10)
        self._release()

    def _release(self) -> None:
        self.seqs.release()
        self.page.close()
        self._file.close()  # and the page's file goes with it
        self.plant.close()


def _case_builders(cpus: set[int]) -> list[tuple[str, Callable[[], object]]]:
    """The cases this machine can run, as (name, how to start it)."""
    builders: list[tuple[str, Callable[[], object]]] = [(ONE_PROCESS, OneProcess), (WITH_LINK, OneProcessWithLink)]
    if len(cpus) > 1:
        loop_cpu = max(cpus)  # the tie-break of sqs_cosim.cpu_affinity
        other_cpu = max(cpus - {loop_cpu})
        builders.append((ONE_CPU, lambda: TwoProcesses((loop_cpu, loop_cpu))))
    builders.append((ANY_CPU, lambda: TwoProcesses((None, None))))
    if len(cpus) > 1:
        builders.append((SPIN_UDP, lambda: TwoProcesses((loop_cpu, other_cpu), spin=True)))
        if shared_memory_works():
            builders.append((SPIN_SHARED, lambda: SharedMemory((loop_cpu, other_cpu))))
    return builders


def run(rounds: int, steps: int) -> int:
    steps = min(steps, 2000)
    with started_cases(_case_builders(os.sched_getaffinity(0))) as cases:
        figures = alternate(cases, rounds, steps)
    report(f"bench split: per 10 ms step, median of {rounds} alternating rounds of {steps} steps "
           "(no result file)", figures, ONE_PROCESS)
    work = figures[ONE_PROCESS]
    print(f"  the bridge's link code, warm and with no switches, adds {figures[WITH_LINK] - work:.1f} us/step")
    blocking = min(figures[k] for k in (ONE_CPU, ANY_CPU) if k in figures)
    print(f"  the cheapest blocking exchange (raw UDP) adds {blocking - work:.1f} us/step")
    for name in (SPIN_UDP, SPIN_SHARED):
        if name in figures:
            print(f"  {name} adds {figures[name] - work:.1f} us/step")
    return 0


if __name__ == "__main__":
    if sys.argv[1] == "controller":
        _serve_controller(int(sys.argv[2]), cpu_argument(sys.argv[3]), sys.argv[4] == "True")
    elif sys.argv[1] == "controller-shared":
        _serve_controller_shared(sys.argv[2], cpu_argument(sys.argv[3]))
