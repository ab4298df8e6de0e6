"""The fixed-step algorithm: it owns integer time and the step order.

Each controller period, at plant step k (time k * plant_step):
  1. the controller slave gets the plant state measured at t_k and returns commands;
  2. the commands are held while the plant takes `decimation` steps to t_{k+decimation};
  3. every observer sees the record of the period (state at t_k, commands, applied thrust).
State and reference are thus compared at the same instant t_k.

A run ends complete, or incomplete with a reason (Ctrl-C, SIGTERM, an FMU or controller
error); either way observers are finished, so what was computed is on disk.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Protocol, Sequence

import numpy as np

from bridge.state_codec import AngleUnwrapper, decode_state, encode_state, quantize_commands

from ..errors import SqsCosimError
from .plant import FmuPlant
from .signals import RunStopped
from .timebase import Timebase


@dataclasses.dataclass(frozen=True)
class StepRecord:
    """One controller period. eta, nu: the plant's state at time_s (before the period);
    commands: held over the period; thrust_n: what the plant applied over it."""

    index: int
    time_s: float
    eta: np.ndarray
    nu: np.ndarray
    commands: np.ndarray
    thrust_n: np.ndarray
    controller_output: object | None


class ControllerSlave(Protocol):
    def commands(self, step: int, time_us: int, plant: FmuPlant) -> np.ndarray:
        """Thruster commands for the plant state at `time_us`."""

    @property
    def last_output(self) -> object | None:
        """What the controller computed in the last call (for the recorder), if it can say."""


class InProcessController:
    """The controller in this process, fed through the link's float32 quantization
    (`bridge.state_codec`) so that the trajectory equals a MAVLink lockstep run's."""

    def __init__(self, controller) -> None:
        self.controller = controller
        self._unwrapper = AngleUnwrapper()
        self.last_output = None

    def commands(self, step: int, time_us: int, plant: FmuPlant) -> np.ndarray:
        message = encode_state(time_us, plant.eta[:3], plant.quaternion, plant.nu)
        eta, nu = decode_state(message, self._unwrapper)
        self.last_output = self.controller.step(time_us * 1e-6, eta, nu)
        return quantize_commands(self.last_output.commands)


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
) -> Outcome:
    """Run `plant_steps` plant steps (a whole number of controller periods)."""
    decimation = timebase.decimation
    if plant_steps % decimation:
        raise ValueError("plant_steps must be a whole number of controller periods")
    step_s = timebase.plant_step_s
    done_periods = 0
    complete, reason = False, ""
    wall_start = time.perf_counter()
    try:
        for k in range(0, plant_steps, decimation):
            eta, nu = plant.eta.copy(), plant.nu.copy()
            commands = controller.commands(k, k * timebase.plant_step_us, plant)
            plant.set_commands(commands)
            for j in range(k, k + decimation):
                plant.step(timebase.time_s(j), step_s)
            record = StepRecord(done_periods, timebase.time_s(k), eta, nu, commands,
                                plant.thrust_n.copy(), controller.last_output)
            for observer in observers:
                observer.on_step(record)
            done_periods += 1
        complete = True
    except KeyboardInterrupt:
        reason = "interrupted (SIGINT)"
    except RunStopped as exc:
        reason = str(exc)
    except SqsCosimError as exc:
        reason = str(exc)
    finally:
        outcome = Outcome(
            complete=complete,
            reason=reason,
            controller_steps=done_periods,
            plant_steps=done_periods * decimation,
            sim_time_s=timebase.time_s(done_periods * decimation),
            wall_time_s=time.perf_counter() - wall_start,
        )
        for observer in observers:
            observer.on_finish(outcome)
    return outcome
