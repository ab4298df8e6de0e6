"""`sqs-cosim plant --sitl ardupilot`: the plant behind ArduPilot SITL's JSON physics link, as
the run skeleton's controller slave (`SitlJsonMode`).

Real ArduSub SITL (the autopilot's own code, built for a PC) sends its servo outputs each
frame and blocks until the physics answers (libraries/SITL/SIM_JSON.cpp, JSON::update); here
the physics is the plant of any source (our FMU, a mapped FMU, an SSP system), with the
manipulators, recorder and summary of every mode. The wire is `bridge.sitl.wire`.

Lockstep by frame. The skeleton's period is SITL's frame, 1/frame_rate (`sitl_experiment`:
the plant's communication step and the period are both the frame, whole microseconds, so
the master's integer timebase holds the time exactly and SITL's clock, which follows our
timestamps, with it). Period k:

  1. the state at t_k answers the last frame (to that frame's sender), stamped t_k since the
     last (re)start: SITL's first frame gets the initial state at timestamp 0, so SITL starts
     from the experiment's start state and time, and its boot outputs drive nothing;
  2. the next new frame is awaited: a resend (the same frame_count) gets the same reply
     again without a step; a frame_count that goes back is a SITL restart, and the plant
     returns to its initial state, answered at once at timestamp 0; skipped counts are
     counted; datagrams that are not servo packets are counted and ignored;
  3. its PWM (made by SITL from the state at t_k) becomes the thruster commands (`ardusub.esc`, through the vehicle file's
     [ardusub] table; MOT_n_DIRECTION stays ArduSub's own, applied in its mixer).

The accelerometer reads the plant's specific force where the plant gives one (our FMU, from
the dynamics), else the finite difference of the NED velocity over the frame, which lags by
half a frame (`wire.finite_difference_accel`); the summary says which.
"""

from __future__ import annotations

import dataclasses
import socket
import sys
import time
from typing import Any

import numpy as np

from ...controller.offline_design import Design
from ...cosim.execution import Outcome
from ...cosim.manipulators import SensedPlant
from ...cosim.run_summary import CONTROLLER_SECTION, MODE_SECTION
from ...cosim.summary_schema import SITL_JSON
from ...cosim.timebase import US_PER_S, Timebase
from ...errors import ConfigError, FmuError, LinkError, SqsCosimError
from ...experiment import Experiment
from ...vehicle.kinematics import rotation_body_to_ned, specific_force_body
from ...vehicle.params import N_THRUSTER_SLOTS, VehicleParams
from ..ardusub.esc import thruster_commands
from ..ardusub.table import require_ardusub_table
from ..ardusub.vehicle import LIMIT_DISARM_WAIT_S
from . import wire
from .summary import SITL_SECTION

SITL_KINDS = ("ardupilot",)     # --sitl: whose SITL (ArduPilot's JSON link, SIM_JSON.cpp)
DEFAULT_FRAME_RATE_HZ = wire.DEFAULT_FRAME_RATE_HZ
HOME_ALTITUDE_M = wire.HOME_ALTITUDE_M
POLL_S = 0.1                    # a wait for a frame wakes this often (a signal is then seen)
AFTER_RUN_S = 5.0               # after the duration: SITL's ground station has its closing to do
AFTER_RUN_NEUTRAL_S = 2.0       # ... cut short once SITL's outputs have been neutral this long
AFTER_RUN_WAIT_S = 2.0          # ... or once no frame has come for this long (wall)
RECV_BYTES = 2048               # more than any servo packet: a longer datagram is counted, not cut


@dataclasses.dataclass(frozen=True)
class SitlOptions:
    kind: str = "ardupilot"
    bind: str = wire.DEFAULT_BIND
    port: int = wire.DEFAULT_PORT
    frame_rate_hz: float = DEFAULT_FRAME_RATE_HZ
    connect_timeout_s: float = 60.0     # for SITL's first frame
    idle_s: float = 10.0                # no frame for this long ends the run (SITL resends every ~1 s)
    after_run_s: float = AFTER_RUN_S    # SITL's time the plant, held, answers after the duration (0: none)
    port_file: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in SITL_KINDS:
            raise ConfigError(f"--sitl must be one of {', '.join(SITL_KINDS)}, got {self.kind!r}")
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"--port must be 0..65535, got {self.port}")
        if wire.frame_period_us(self.frame_rate_hz) is None:
            raise ConfigError(wire.rate_not_whole_us(self.frame_rate_hz, "--sitl-rate"))
        if not self.after_run_s >= 0:
            raise ConfigError(f"after_run_s must be >= 0, got {self.after_run_s}")
        for name in ("connect_timeout_s", "idle_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"--{name.replace('_', '-')} must be positive, got {getattr(self, name)}")

    @property
    def frame_period_us(self) -> int:
        return wire.frame_period_us(self.frame_rate_hz)


def sitl_experiment(experiment: Experiment, options: SitlOptions) -> Experiment:
    """The experiment as the skeleton runs it behind SITL: one period per frame (SITL's ArduSub
    is the controller; its frame is the period). The plant steps at the experiment's own step
    where that divides the frame (0.5 ms: five steps a frame), else once a frame (the helix's
    10 ms does not divide 2.5 ms; our FMU's RK4 keeps its internal_step either way)."""
    frame_us = options.frame_period_us
    step_us = round(experiment.plant_step_s * US_PER_S)
    whole = step_us > 0 and abs(step_us - experiment.plant_step_s * US_PER_S) < 1e-6
    plant_us = step_us if whole and frame_us % step_us == 0 else frame_us
    return experiment.with_changes(plant_step_s=plant_us / US_PER_S, controller={"dt_s": frame_us / US_PER_S})


def _ned_velocity(plant) -> np.ndarray:
    return rotation_body_to_ned(*plant.eta[3:6]) @ plant.nu[:3]


class SitlJsonMode:
    """The controller slave of the SITL mode: ArduPilot SITL across the JSON link."""

    name = SITL_JSON

    def __init__(self, options: SitlOptions, vehicle: VehicleParams, log=None):
        self.options = options
        self._motors = require_ardusub_table(vehicle)
        self.log = log if log is not None else (lambda text: print(text, file=sys.stderr, flush=True))
        self._sock: socket.socket | None = None
        self._period_us = options.frame_period_us
        self._frame: wire.ServoFrame | None = None     # the frame being stepped (answered next period)
        self._sender = None
        self._senders: set = set()
        self._last_count: int | None = None
        self._last_reply: bytes | None = None
        self._pending = False                           # a frame stepped and not answered yet
        self._limit_us: int | None = None               # when the run's [limits] were crossed
        self._restart_us = 0                            # master time of the last (re)start
        self._previous_velocity: np.ndarray | None = None
        self._plant = None
        self._acceleration = None
        self.counters = {"frames": 0, "frames_32": 0, "resends": 0, "missed_frames": 0, "rate_mismatches": 0,
                         "after_run_frames": 0}
        self.malformed = dict.fromkeys(wire.MALFORMED_KINDS, 0)
        self.restarts: list[dict[str, Any]] = []
        self._rates: list[int] = []

    # -- the skeleton's protocol -----------------------------------------------------

    def open(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.options.bind, self.options.port))
        except OSError as exc:
            sock.close()
            raise ConfigError(f"cannot listen for SITL on udp {self.options.bind}:{self.options.port}: "
                              f"{exc.strerror or exc}; give --port another port (and SITL the same), or --bind "
                              "an address of this machine") from None
        sock.settimeout(POLL_S)
        self._sock = sock
        if not _loopback(self.options.bind):
            self.log(f"sqs-cosim plant: warning: listening for SITL on {self.options.bind}, beyond loopback: any "
                     "sender that reaches it steps the plant and gets its state")

    def connect(self, experiment: Experiment, design: Design, timebase: Timebase):
        if timebase.controller_period_us != self._period_us:
            raise ConfigError(f"the SITL mode takes one frame of {self._period_us} us per period; run it on "
                              "sitl_experiment(experiment)")
        host, port = self._sock.getsockname()[:2]
        if self.options.port_file:
            _write_port_file(self.options.port_file, f"{host}:{port}")
        self.log(f"sqs-cosim plant: waiting for ArduPilot SITL's servo frames on udp {host}:{port} "
                 f"(--model JSON:{host}; SIM_RATE_HZ {self.options.frame_rate_hz:g}; home altitude 0)")
        frame = self._receive(time.monotonic() + self.options.connect_timeout_s, first=True)
        rate_hz = frame.frame_rate_hz
        if not wire.rate_matches(rate_hz, self.options.frame_rate_hz):
            if wire.frame_period_us(rate_hz) is None:
                raise ConfigError(wire.rate_not_whole_us(rate_hz, "SITL's frame rate (its SIM_RATE_HZ)"))
            raise ConfigError(f"SITL's frame rate (its SIM_RATE_HZ) is {rate_hz} Hz and the plant's "
                              f"{self.options.frame_rate_hz:g} Hz: give --sitl-rate {rate_hz}, or set SIM_RATE_HZ "
                              f"{self.options.frame_rate_hz:g} in SITL")
        self._accept(frame)
        return self

    last_output = None  # no controller diagnostics across this link

    def commands(self, step: int, time_us: int, plant) -> np.ndarray:
        if self._plant is None:  # period 0: the plant at its initial state
            self._plant = plant._plant if isinstance(plant, SensedPlant) else plant  # for the last answer
            keep = getattr(plant, "keep_start", None)
            if keep is not None:
                keep()
            accelerations = getattr(plant, "accelerations", None)  # our FMU's, or a mapping's roles
            self._acceleration = "plant" if accelerations is not None and accelerations() is not None \
                else "finite_difference"
        # The state at t_k answers the last frame (SITL's first: the initial state at timestamp 0,
        # so that SITL's first state and clock are the experiment's start); the next frame's PWM,
        # made from that state, drives the plant over this period.
        self._answer(time_us, plant)
        self._accept(self._next_frame(time_us, plant))
        self._previous_velocity = _ned_velocity(plant)
        return np.array(thruster_commands(self._frame.pwm_us, self._motors.motor_thruster, N_THRUSTER_SLOTS))

    def on_limit(self, step: int, time_us: int, plant) -> tuple[np.ndarray, bool]:
        """After the experiment's [limits] are crossed (`cosim.execution`) SITL's ArduSub goes on
        flying the plant, as the vehicle would, while its ground station (seeing the crossing
        too) sends neutral and disarms it: its frames are served until its outputs are all
        neutral, or for LIMIT_DISARM_WAIT_S if they never are."""
        if self._limit_us is None:
            self._limit_us = time_us
        commands = self.commands(step, time_us, plant)
        if not np.any(commands):
            return commands, True
        if time_us - self._limit_us >= LIMIT_DISARM_WAIT_S * 1e6:
            self.log(f"sqs-cosim plant: a limit was crossed and SITL's outputs are not neutral "
                     f"{LIMIT_DISARM_WAIT_S:g} s later; the run ends")
            return commands, True
        return commands, False

    def finish(self, outcome: Outcome) -> dict[str, Any]:
        if self._plant is not None and self._pending and self._sock is not None:
            # The last frame's answer: the state at the end (SITL blocks until it comes).
            try:
                self._answer(outcome.controller_steps * self._period_us, self._plant)
            except SqsCosimError as exc:  # the summary is still written; SITL's wait ends on its side
                self.log(f"sqs-cosim plant: the last frame got no answer: {exc}")
        if (outcome.complete or outcome.limit) and self._plant is not None and self._sock is not None:
            self._serve_after_run(outcome.controller_steps * self._period_us)
        # The controller is SITL's ArduSub (and whatever drives it), not in this process.
        return (MODE_SECTION.values(mode=self.name) | CONTROLLER_SECTION.part(theta_hat_final=None)
                | SITL_SECTION.values(sitl=self.report()))

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    # -- the frames ------------------------------------------------------------------

    def report(self) -> dict[str, Any]:
        host, port = (self._sock.getsockname()[:2] if self._sock is not None else (self.options.bind, self.options.port))
        lag = 0.0 if self._acceleration in (None, "plant") else self._period_us / US_PER_S / 2
        return SITL_SECTION.keys[0].build(
            bind=host, port=port, frame_rate_hz=self.options.frame_rate_hz, frame_period_us=self._period_us,
            sitl_frame_rate_hz=[min(self._rates), max(self._rates)] if self._rates else None,
            **self.counters, restarts=self.restarts, malformed=dict(self.malformed), senders=len(self._senders),
            acceleration=self._acceleration or "plant", acceleration_lag_s=lag, home_altitude_m=HOME_ALTITUDE_M)

    def _serve_after_run(self, end_us: int) -> None:
        """After the experiment's duration (or a limit's end) SITL's ArduSub is still flying, and its
        ground station has its closing to do (neutral, disarm, and a heartbeat that confirms it), which needs
        SITL's clock to run: the plant, held at its end state (not stepped, not recorded),
        answers each new frame with the time advancing, for up to after_run_s of SITL's time,
        less once SITL's outputs have been neutral for AFTER_RUN_NEUTRAL_S or no frame has come
        for AFTER_RUN_WAIT_S (as the in-process emulation serves its station after the run)."""
        time_us, neutral_us = end_us, None
        try:
            while time_us - end_us < self.options.after_run_s * US_PER_S:
                frame = self._receive(time.monotonic() + AFTER_RUN_WAIT_S)
                if frame.frame_count == self._last_count:
                    self.counters["resends"] += 1
                    self._send(self._last_reply)
                    continue
                self._last_count = frame.frame_count
                self.counters["after_run_frames"] += 1
                time_us += self._period_us
                self._previous_velocity = _ned_velocity(self._plant)
                self._answer(time_us, self._plant)
                neutral = not any(thruster_commands(frame.pwm_us, self._motors.motor_thruster, N_THRUSTER_SLOTS))
                neutral_us = (neutral_us if neutral_us is not None else time_us) if neutral else None
                if neutral_us is not None and time_us - neutral_us >= AFTER_RUN_NEUTRAL_S * US_PER_S:
                    return
        except (SqsCosimError, KeyboardInterrupt):  # SITL gone, or a stop: the run is over all the same
            return

    def _accept(self, frame: wire.ServoFrame) -> None:
        self._frame = frame
        self._pending = True
        self._last_count = frame.frame_count
        self.counters["frames"] += 1
        self.counters["frames_32"] += len(frame.pwm_us) == 32
        self._rates = [min(self._rates[0], frame.frame_rate_hz), max(self._rates[1], frame.frame_rate_hz)] \
            if self._rates else [frame.frame_rate_hz, frame.frame_rate_hz]
        if not wire.rate_matches(frame.frame_rate_hz, self.options.frame_rate_hz):
            self.counters["rate_mismatches"] += 1

    def _next_frame(self, time_us: int, plant) -> wire.ServoFrame:
        """The next new frame; resends answered on the way, a restart acted on."""
        while True:
            frame = self._receive(time.monotonic() + self.options.idle_s)
            kind, missed = wire.frame_kind(frame.frame_count, self._last_count)
            if kind == wire.RESEND:
                self.counters["resends"] += 1
                self._send(self._last_reply)
                continue
            if kind == wire.RESTART:  # answered at once with the initial state, at timestamp 0 again
                self._restart(frame, time_us, plant)
                self._accept(frame)
                self._answer(time_us, plant)
                continue
            self.counters["missed_frames"] += missed
            return frame

    def _restart(self, frame: wire.ServoFrame, time_us: int, plant) -> None:
        restart = getattr(plant, "restart", None)
        if restart is None:
            raise FmuError(f"SITL restarted (frame_count {self._last_count} -> {frame.frame_count}) and this plant "
                           "cannot go back to its initial state (only our FMU can): start the plant again")
        restart(time_us / US_PER_S)
        self.restarts.append({"t_s": time_us / US_PER_S, "frame_count_before": self._last_count,
                              "frame_count_after": frame.frame_count})
        self._restart_us = time_us
        self.log(f"sqs-cosim plant: SITL restarted (frame_count {self._last_count} -> {frame.frame_count}) at "
                 f"t = {time_us / US_PER_S:g} s; the plant is back at its initial state")
        self._previous_velocity = None

    def _receive(self, deadline: float, first: bool = False) -> wire.ServoFrame:
        """The next servo packet (from anyone: the reply goes to its sender); the rest counted."""
        while True:
            try:
                data, sender = self._sock.recvfrom(RECV_BYTES)
            except (socket.timeout, ConnectionRefusedError, ConnectionResetError):
                # An answer to a sender that is gone (a SITL that stopped) draws an ICMP "port
                # unreachable", which some systems report on the next receive even on an unconnected
                # socket (Windows; Linux only on connected ones): not ours to end the run on.
                if time.monotonic() > deadline:
                    host, port = self._sock.getsockname()[:2]
                    if first:
                        raise LinkError(f"no servo frame from ArduPilot SITL on udp {host}:{port} within "
                                        f"--connect-timeout-s {self.options.connect_timeout_s:g} s: start SITL with "
                                        f"--model JSON:{host} (sim_vehicle.py -v ArduSub --model JSON) sending to "
                                        f"port {port}")
                    raise LinkError(f"ArduPilot SITL sent no servo frame for {self.options.idle_s:g} s on udp "
                                    f"{host}:{port} (SITL re-sends every second while it waits): it has stopped")
                continue
            problem = wire.packet_problem(data)
            if problem is not None:
                self.malformed[problem] += 1
                continue
            self._sender = sender
            self._senders.add(sender)
            return wire.decode_servo_packet(data)

    # -- the replies -----------------------------------------------------------------

    def _answer(self, time_us: int, plant) -> None:
        self._pending = False
        self._last_reply = reply_bytes(self._state(time_us, plant))
        self._send(self._last_reply)

    def _state(self, time_us: int, plant) -> wire.PhysicsState:
        velocity = _ned_velocity(plant)
        if self._acceleration == "plant":
            _, specific_force = plant.accelerations()
        else:
            dt_s = self._period_us / US_PER_S
            accel_ned = wire.finite_difference_accel(velocity, self._previous_velocity, dt_s)
            accel_body = rotation_body_to_ned(*plant.eta[3:6]).T @ accel_ned
            specific_force = specific_force_body(plant.eta, accel_body)
        return wire.PhysicsState(
            timestamp_s=(time_us - self._restart_us) / US_PER_S, gyro_rad_s=plant.nu[3:6],
            accel_body_m_s2=specific_force, position_ned_m=plant.eta[:3], velocity_ned_m_s=velocity,
            quaternion_wxyz=plant.quaternion)

    def _send(self, data: bytes) -> None:
        try:
            self._sock.sendto(data, self._sender)
        except OSError as exc:  # SITL gone: it resends if it is there, else the idle limit ends the run
            self.log(f"sqs-cosim plant: could not answer SITL at {self._sender}: {exc}")


def reply_bytes(state: wire.PhysicsState) -> bytes:
    """The reply of a state; a plant state SITL cannot read (NaN, infinite) is the plant's error."""
    try:
        return wire.encode_reply(state)
    except ValueError as exc:
        raise FmuError(f"the plant's state at t = {state.timestamp_s:g} s cannot go to SITL: {exc} (SITL's parser "
                       "reads plain numbers only)") from None


def _loopback(address: str) -> bool:
    import ipaddress

    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return address == "localhost"


def _write_port_file(path: str, text: str) -> None:
    import os

    tmp = f"{path}.tmp"
    with open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text + "\n")
    os.replace(tmp, path)
