"""The link's impairments between the vehicle and the controller, configured as `[link]`:

    [link]
    state_latency_ms = 50.0      # the state sent to the controller arrives this late
    command_latency_ms = 50.0    # and the commands sent back
    jitter_ms = 10.0             # each message later still by a uniform draw in [0, jitter]
    loss_probability = 0.05      # each message lost with this probability, independently
    failsafe_timeout_ms = 100.0  # default: command latency + jitter + 3 controller periods
    seed = 0                     # default: derived from experiment.seed

They act on the master's integer time (`cosim.execution`), the same in every mode, so a
lockstep run stays the in-process run bit for bit with them on. Each controller period the
vehicle sends the state it navigates to (one draw: lost or not, one draw: its jitter); the
controller, at each period, is handed the newest state (by send time) that has arrived; the
first, of t = 0, arrives at once, as a connection's set-up would carry it (so the controller
is asked every period, as a lockstep controller process requires: its stamps advance by one
period). Each answer it gives is sent back the same way; the plant
applies the newest command that has arrived, held while no newer one comes, until it is older
(against its send time) than `failsafe_timeout_ms`: then zero thrust, as the real-time plant's
failsafe does (`bridge.vehicle_link.RealtimeControllerProxy`). Arrivals count at the first
controller period at or after them (the controller acts only at its periods).

In a real-time run the master's periods are paced to the wall clock, so the impairments act
at wall times too (quantized to the controller period), on top of what the real link does.
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from .summary_schema import Key, Section

LINK_KEYS = ("state_latency_ms", "command_latency_ms", "jitter_ms", "loss_probability", "failsafe_timeout_ms", "seed")
FAILSAFE_PERIODS = 3  # the real-time plant's default failsafe timeout: 3 controller periods (VehicleOptions)
_LINK_STREAM = 1 << 20  # the link's SeedSequence spawn key, apart from the sensors' (their indices)


def validate_link(table: Any, origin: str) -> dict[str, Any] | None:
    """The [link] table, checked, every key but an absent failsafe_timeout_ms/seed filled in
    (None: the key's default); None for no table."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise ConfigError(f"{origin}: [link] must be a table")
    for key in table:
        if key not in LINK_KEYS:
            raise ConfigError(f"{origin}: unknown key 'link.{key}'; expected one of {', '.join(LINK_KEYS)}")
    result: dict[str, Any] = {}
    for key in LINK_KEYS[:5]:
        value = table.get(key, None if key == "failsafe_timeout_ms" else 0.0)
        if value is None:
            result[key] = None
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ConfigError(f"{origin}: 'link.{key}' must be a number >= 0, got {value!r}")
        if key == "loss_probability" and value >= 1:
            raise ConfigError(f"{origin}: 'link.loss_probability' must be below 1 (a link that loses everything "
                              f"carries nothing), got {value!r}")
        result[key] = float(value)
    seed = table.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ConfigError(f"{origin}: 'link.seed' must be an integer >= 0 (the losses must be repeatable), "
                          f"got {seed!r}")
    result["seed"] = seed
    return result


def link_generator(settings: dict[str, Any], experiment_seed: int) -> np.random.Generator:
    if settings["seed"] is not None:
        return np.random.default_rng(settings["seed"])
    return np.random.default_rng(np.random.SeedSequence(entropy=experiment_seed, spawn_key=(_LINK_STREAM,)))


class _Channel:
    """One direction: messages sent at integer times, arriving late or never."""

    def __init__(self, latency_ms: float, jitter_ms: float, loss: float, rng: np.random.Generator):
        self.latency_us = int(round(latency_ms * 1000))
        self.jitter_us = jitter_ms * 1000
        self.loss = loss
        self.rng = rng
        self._in_flight: list[tuple[int, int, Any]] = []
        self.newest: tuple[int, Any] | None = None  # (send time, payload) of the newest arrived
        self.sent = self.lost = 0

    def send(self, time_us: int, payload: Any, at_once: bool = False) -> None:
        lost, jitter = self.rng.random(), self.rng.random()  # always both, in this order
        self.sent += 1
        if at_once:
            heapq.heappush(self._in_flight, (time_us, time_us, payload))
            return
        if lost < self.loss:
            self.lost += 1
            return
        heapq.heappush(self._in_flight, (time_us + self.latency_us + int(jitter * self.jitter_us), time_us, payload))

    def receive(self, time_us: int) -> tuple[int, Any] | None:
        """The newest message (by send time) arrived by time_us, or None yet."""
        while self._in_flight and self._in_flight[0][0] <= time_us:
            _, sent_us, payload = heapq.heappop(self._in_flight)
            if self.newest is None or sent_us > self.newest[0]:
                self.newest = (sent_us, payload)
        return self.newest


class LinkImpairment:
    """The [link] of one run (see the module doc): `state` what the controller is handed,
    `commands` what the plant applies."""

    def __init__(self, settings: dict[str, Any], controller_period_us: int, experiment_seed: int):
        rng = link_generator(settings, experiment_seed)
        jitter = settings["jitter_ms"]
        self._state = _Channel(settings["state_latency_ms"], jitter, settings["loss_probability"], rng)
        self._commands = _Channel(settings["command_latency_ms"], jitter, settings["loss_probability"], rng)
        timeout_ms = settings["failsafe_timeout_ms"]
        if timeout_ms is None:
            timeout_ms = settings["command_latency_ms"] + jitter + FAILSAFE_PERIODS * controller_period_us / 1000
        self.failsafe_us = int(round(timeout_ms * 1000))
        self.failsafe_periods = 0
        self.max_state_age_us = 0
        self._zero: np.ndarray | None = None

    def state(self, time_us: int, eta: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Send the state of time_us; the newest arrived (eta, nu) (the first at once)."""
        self._state.send(time_us, (np.array(eta, dtype=float), np.array(nu, dtype=float)),  # copies: a plant's
                         at_once=self._state.sent == 0)                                   # arrays may be reused
        newest = self._state.receive(time_us)
        self.max_state_age_us = max(self.max_state_age_us, time_us - newest[0])
        return newest[1]

    def commands(self, time_us: int, commands: np.ndarray | None, n_commands: int) -> np.ndarray:
        """Send the controller's answer (None: it was not asked); the commands the plant applies."""
        if commands is not None:
            self._commands.send(time_us, np.array(commands, dtype=float))
        newest = self._commands.receive(time_us)
        if newest is not None and time_us - newest[0] <= self.failsafe_us:
            return newest[1]
        if newest is not None:
            self.failsafe_periods += 1
        if self._zero is None or len(self._zero) != n_commands:
            self._zero = np.zeros(n_commands)
        return self._zero

    def summary(self) -> dict[str, Any]:
        return LINK_IMPAIRMENT_SECTION.part(link_impairment_counts=LINK_COUNTS.build(
            states_sent=self._state.sent, states_lost=self._state.lost, commands_sent=self._commands.sent,
            commands_lost=self._commands.lost, failsafe_periods=self.failsafe_periods,
            failsafe_timeout_ms=self.failsafe_us / 1000, max_state_age_ms=self.max_state_age_us / 1000))


def no_link_summary() -> dict[str, Any]:
    return LINK_IMPAIRMENT_SECTION.part(link_impairment_counts=None)


LINK_COUNTS = Key("link_impairment_counts", "object|null", "", "what the [link] impairments did (null: no [link])",
                  when=frozenset({"finished"}), fields=(
                      Key("states_sent", "integer", "", "states the vehicle sent the controller (one a period)"),
                      Key("states_lost", "integer", "", "of them, lost (loss_probability)"),
                      Key("commands_sent", "integer", "", "answers the controller sent back"),
                      Key("commands_lost", "integer", "", "of them, lost"),
                      Key("failsafe_periods", "integer", "", "periods of zero thrust: the newest command older "
                          "than the failsafe timeout"),
                      Key("failsafe_timeout_ms", "number", "ms", "the timeout used"),
                      Key("max_state_age_ms", "number", "ms", "the oldest state the controller was handed, "
                          "against the time it was handed"),
                  ))
LINK_IMPAIRMENT_SECTION = Section("link impairments", "tracking_run.base_summary, LinkImpairment.summary", (
    Key("link_impairments", "object|null", "ms", "the [link] table (null: none): state_latency_ms, "
        "command_latency_ms, jitter_ms, loss_probability, failsafe_timeout_ms, seed (null: their defaults)"),
    LINK_COUNTS,
))
