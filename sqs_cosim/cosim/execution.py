"""The fixed-step algorithm: it owns integer time and the step order.

Each controller period, at plant step k (time k * plant_step):
  1. the controller slave gets the plant state measured at t_k and returns commands;
  2. the commands are held while the plant takes `decimation` steps to t_{k+decimation};
  3. every observer sees the record of the period (state at t_k, commands, applied thrust).
State and reference are thus compared at the same instant t_k.

Manipulators (optional) act at fixed points of that order: `sensed` changes the state the
controller reads, `commands` what the plant receives, `before_step` the plant's inputs before
each plant step. A pacer (optional) holds the end of each controller period to wall time.

Limits (optional, `sqs_cosim.limits`): each period the position the controller is handed
(after the sensing manipulators, rounded to float32 as the link carries it) is checked against
them. From the first period that crosses one, the slave's `on_limit` replaces `commands`: by
default neutral (zero) commands without a step of the law; a remote slave still hands the
state on (so the controller sees the crossing too) and may ask for more periods (the ArduSub
vehicle's, until it is disarmed). After the last of those periods the run ends incomplete with
the limit named; what came before is in result.csv, every row.

Perception and link (optional, `cosim.navigation`, `cosim.link_impairment`): the sensors
sample the true state when due (at plant steps), the navigation's output replaces the true
state the controller reads (before the sensing manipulators), and the link delays or loses
the state handed to the controller and the commands sent back; all on integer time. Limits
check what the controller is handed; a limit's neutral answer bypasses the link.

A run ends complete, or incomplete with a reason (Ctrl-C, SIGTERM, an FMU or controller
error, a limit); either way observers are finished, so what was computed is on disk. A
complete run's outcome carries the plant's state at the stop time (`final_state`), after the
last period.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable, Protocol, Sequence

import numpy as np

from ..errors import SqsCosimError, describe_error
from ..limits import LIMIT_REASON, LimitWatch
from ..vehicle.params import N_THRUSTER_SLOTS
from .fmu_plant import FmuPlant
from .link_impairment import LinkImpairment
from .manipulators import Manipulator, SensedPlant
from .navigation import Perception
from .pacing import RealTimePacer
from .state_codec import AngleUnwrapper, decode_state, encode_state, quantize_commands, to_float32
from .stop_signals import RunStopped, stop_at_period_end
from .timebase import US_PER_S, Timebase


@dataclasses.dataclass(slots=True)  # not frozen: made every period, and frozen costs 7x to make
class StepRecord:
    """One controller period. eta, nu: the plant's state at time_s (before the period);
    commands: held over the period (a plant that holds its controller: its own, `own_commands`);
    thrust_n: what the plant applied over it."""

    index: int
    time_s: float
    eta: np.ndarray
    nu: np.ndarray
    commands: np.ndarray
    thrust_n: np.ndarray
    controller_output: object | None
    estimate: tuple[np.ndarray, np.ndarray] | None = None  # the navigation's (eta, nu), when it estimates


class ControllerSlave(Protocol):
    def commands(self, step: int, time_us: int, plant: FmuPlant) -> np.ndarray:
        """Thruster commands for the plant state at `time_us`."""

    @property
    def last_output(self) -> object | None:
        """What the controller computed in the last call (for the recorder), if it can say."""

    # Optional: on_limit(step, time_us, plant) -> (commands, may_end), in place of `commands`
    # from the period whose state crossed a limit on (`neutral_on_limit` when absent).


def neutral_on_limit(step: int, time_us: int, plant) -> tuple[np.ndarray, bool]:
    """A limit's default answer: neutral (zero) commands, no step of the law, and the run ends
    after this period."""
    return np.zeros(N_THRUSTER_SLOTS), True


class InProcessController:
    """The controller in this process, fed through the link's float32 quantization
    (`cosim.state_codec`) so that the trajectory equals a MAVLink lockstep run's."""

    def __init__(self, controller) -> None:
        self.controller = controller
        self._unwrapper = AngleUnwrapper()
        self.last_output = None

    def commands(self, step: int, time_us: int, plant: FmuPlant) -> np.ndarray:
        message = encode_state(time_us, plant.eta[:3], plant.quaternion, plant.nu)
        eta, nu = decode_state(message, self._unwrapper)
        self.last_output = self.controller.step(time_us * 1e-6, eta, nu)
        return quantize_commands(self.last_output.commands)


class ConstantCommands:
    """An open-loop controller slave: the same commands every period (tests, benchmarks,
    open-loop runs of a plant)."""

    last_output = None

    def __init__(self, commands) -> None:
        self._commands = np.asarray(commands, dtype=float)

    def commands(self, step: int, time_us: int, plant) -> np.ndarray:
        return self._commands


class Observer(Protocol):
    def on_step(self, record: StepRecord) -> None: ...

    def on_finish(self, outcome: "Outcome") -> None: ...


@dataclasses.dataclass(frozen=True)
class Outcome:
    complete: bool
    reason: str
    controller_steps: int
    plant_steps: int
    sim_time_s: float
    wall_time_s: float
    overruns: int | None = None  # paced runs only
    max_lateness_s: float | None = None
    limit: str | None = None  # the crossed limit that ended the run (`limits.crossed_limit`)
    final_state: tuple[np.ndarray, np.ndarray] | None = None  # (eta, nu) at sim_time_s; complete runs only

    @classmethod
    def not_started(cls, reason: str) -> "Outcome":
        """A run that ended before its first period (e.g. its controller never connected)."""
        return cls(complete=False, reason=reason, controller_steps=0, plant_steps=0, sim_time_s=0.0,
                   wall_time_s=0.0)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")


def run_execution(
    plant: FmuPlant,
    controller: ControllerSlave,
    timebase: Timebase,
    plant_steps: int,
    observers: Sequence[Observer] = (),
    *,
    pacer: RealTimePacer | None = None,
    manipulators: Sequence[Manipulator] = (),
    on_stuck: Callable[[str], None] | None = None,
    limits: LimitWatch | None = None,
    perception: Perception | None = None,
    link: LinkImpairment | None = None,
) -> Outcome:
    """Run `plant_steps` plant steps (a whole number of controller periods). `on_stuck`: see
    `stop_signals.stop_at_period_end` (a stop signal the loop cannot answer, stuck in a call).
    `limits`: the run's limits against its reference (see the module doc)."""
    decimation = timebase.decimation
    if plant_steps % decimation:
        raise ValueError("plant_steps must be a whole number of controller periods")
    step_s = timebase.plant_step_s
    sensing = [m for m in manipulators if type(m).sensed is not Manipulator.sensed]
    commanding = [m for m in manipulators if type(m).commands is not Manipulator.commands]
    stepping = [m for m in manipulators if type(m).before_step is not Manipulator.before_step]
    done_periods = 0
    complete, reason = False, ""
    wall_start = time.perf_counter()
    if pacer is not None:
        pacer.start()
    step_us = timebase.plant_step_us
    plant_step, set_commands = plant.step, plant.set_commands  # bound once: the loop is the hot path
    controller_commands = controller.commands
    keep_state = bool(observers) or bool(sensing) or perception is not None or link is not None
    sampling = perception is not None and perception.samples
    estimate = None
    eta = nu = final_state = None
    crossed = None  # the limit crossed, from its period on
    on_limit = getattr(controller, "on_limit", neutral_on_limit)
    own_commands = getattr(plant, "own_commands", None)  # a plant that holds its controller records its commands
    if own_commands is not None and own_commands() is None:
        own_commands = None
    try:
        with stop_at_period_end(on_stuck) as stop:
            for k in range(0, plant_steps, decimation):
                if stop.reason is not None:
                    raise RunStopped(stop.reason)
                if keep_state:
                    eta, nu = plant.eta.copy(), plant.nu.copy()
                t_k = k * step_us / US_PER_S  # = timebase.time_s(k), inlined
                seen = plant
                if perception is not None or sensing:
                    seen_eta, seen_nu = eta, nu
                    if perception is not None:
                        seen_eta, seen_nu = perception.navigate(k * step_us, eta, nu)
                        estimate = (seen_eta, seen_nu) if perception.estimating else None
                    for manipulator in sensing:
                        seen_eta, seen_nu = manipulator.sensed(t_k, seen_eta, seen_nu)
                    seen = SensedPlant(plant, seen_eta, seen_nu)
                if link is not None and crossed is None:  # the newest state that has reached the controller
                    seen = SensedPlant(plant, *link.state(k * step_us, seen.eta, seen.nu))
                if limits is not None and crossed is None:  # the position the controller is handed
                    crossed = limits.check(k * step_us * 1e-6, to_float32(seen.eta[:3]))
                if crossed is None:
                    commands = controller_commands(k, k * step_us, seen)
                    if link is not None:  # the newest command that has reached the plant
                        commands = link.commands(k * step_us, commands, N_THRUSTER_SLOTS)
                else:
                    commands, may_end = on_limit(k, k * step_us, seen)
                for manipulator in commanding:
                    commands = manipulator.commands(t_k, commands)
                set_commands(commands)
                if stepping or sampling:
                    for j in range(k, k + decimation):
                        t_j = j * step_us / US_PER_S
                        if sampling and j != k and j * step_us >= perception.next_due_us:
                            perception.sample(j * step_us, plant.eta, plant.nu)  # the period's start: navigate
                        for manipulator in stepping:
                            manipulator.before_step(t_j, plant)
                        plant_step(t_j, step_s)
                else:
                    for j in range(k, k + decimation):
                        plant_step(j * step_us / US_PER_S, step_s)
                if pacer is not None:
                    pacer.wait_until((k + decimation) * step_us / US_PER_S)
                if observers:
                    record = StepRecord(done_periods, t_k, eta, nu, commands if own_commands is None else own_commands(),
                                        plant.thrust_n.copy(),
                                        controller.last_output if crossed is None else None, estimate)
                    for observer in observers:
                        observer.on_step(record)
                done_periods += 1
                if crossed is not None and may_end:
                    break
            if stop.reason is not None:  # a signal during the last period
                raise RunStopped(stop.reason)
        if crossed is not None:
            reason = LIMIT_REASON + crossed
        else:
            complete = True
            final_state = (plant.eta.copy(), plant.nu.copy())  # the state at the stop time (result.csv's last row)
    except KeyboardInterrupt:
        reason = "interrupted (SIGINT)"
    except RunStopped as exc:
        reason = str(exc)
    except SqsCosimError as exc:
        reason = str(exc)
    except OSError as exc:  # the machine's: a full disk under a tlog, a folder gone
        reason = describe_error(exc)
    finally:
        outcome = Outcome(
            complete=complete,
            reason=reason,
            controller_steps=done_periods,
            plant_steps=done_periods * decimation,
            sim_time_s=timebase.time_s(done_periods * decimation),
            wall_time_s=time.perf_counter() - wall_start,
            overruns=pacer.overruns if pacer is not None else None,
            max_lateness_s=pacer.max_lateness_s if pacer is not None else None,
            limit=crossed,
            final_state=final_state,
        )
        for observer in observers:
            try:
                observer.on_finish(outcome)
            except SqsCosimError as exc:  # the result writer failed at the end (a full disk): the outcome says so
                if outcome.complete:
                    outcome = dataclasses.replace(outcome, complete=False, reason=str(exc))
    return outcome
