"""Typed options of the two sides of the link, shared by `sqs-cosim plant`, `sqs-cosim
controller` and the launcher of `sqs-cosim run` (the CLI builds them, nothing here parses
arguments). Each default is written once, here: the command line's flags default to None,
meaning these. `to_json` / `from_json` carry them to a child process through the same
constructors. Light to import (the CLI reads the defaults for its help): what opens a link is
imported when a link is opened."""

from __future__ import annotations

import dataclasses
import os
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError

if TYPE_CHECKING:
    from .link import Link
    from .messages import GeoOrigin


PLANT_IDS = (1, 1)              # MAV_COMP_ID_AUTOPILOT1: the vehicle
CONTROLLER_IDS = (1, 191)        # MAV_COMP_ID_ONBOARD_COMPUTER
ARDUSUB_STATION_IDS = (255, 190)  # ArduSub's SYSID_MYGCS default; MAV_COMP_ID_MISSIONPLANNER
ARDUSUB_VEHICLE_IDS = (1, 1)      # SYSID_THISMAV, the autopilot component
PLANT_LINK_ID, CONTROLLER_LINK_ID = 1, 2  # each side signs with its own link id


def side_ids(side: str, autopilot: str) -> tuple[tuple[int, int], tuple[int, int]]:
    """(this side's ids, the peer's) by default, for side "plant" or "controller". The
    emulated ArduSub takes its own from its parameters and hears everyone."""
    if side == "plant":
        return PLANT_IDS, CONTROLLER_IDS
    return (ARDUSUB_STATION_IDS, ARDUSUB_VEHICLE_IDS) if autopilot == "ardusub" else (CONTROLLER_IDS, PLANT_IDS)


@dataclasses.dataclass(frozen=True)
class LinkOptions:
    """One side's MAVLink endpoint, its ids and the peer it accepts (defaults: `side_ids`),
    its signing key file (None: unsigned; "-": read from stdin) and link id, and its tlog."""

    url: str
    system_id: int
    component_id: int
    peer_system_id: int
    peer_component_id: int
    signing_key_file: str | None
    link_id: int
    tlog: str | None = None
    tlog_time: str = "wall"  # the tlog's stamps: wall clock, or sim (`tlog.TlogWriter`)

    def open(self, heartbeat) -> Link:
        from .link import Link
        from .signing import load_key
        from .tlog import TlogWriter
        from .transport import open_transport

        key = load_key(self.signing_key_file) if self.signing_key_file else None
        transport = open_transport(self.url)
        tlog = TlogWriter(self.tlog, self.tlog_time) if self.tlog else None
        return Link(transport, self.system_id, self.component_id, {(self.peer_system_id, self.peer_component_id)},
                    signing_key=key, link_id=self.link_id, tlog=tlog, heartbeat=heartbeat)

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "LinkOptions":
        return cls(**data)


@dataclasses.dataclass(frozen=True)
class VehicleOptions:
    """The vehicle (plant) side's protocol settings."""

    # None: lockstep; else paced at wall time x factor. Always the run's own (`RunOptions`,
    # checked there), so it is not part of `to_json`.
    realtime_factor: float | None = None
    retry_ms: float = 50.0                # lockstep: re-send the state after this long
    max_retries: int = 100                # lockstep: re-sends of one state before the run stops
    timeout_ms: float | None = None       # real time: setpoint age before the failsafe (3 periods)
    loss_s: float = 3.0                   # real time: no setpoint for this long ends the run
    connect_timeout_s: float = 60.0
    gcs: str | None = None
    gcs_rate_hz: float = 10.0
    port_file: str | None = None
    origin: GeoOrigin | None = None       # the local frame's place on Earth (None: messages.DEFAULT_ORIGIN)
    autopilot: str = "generic"            # "generic": the sqs-cosim profile; "ardusub": an emulated ArduSub
    ardusub_params: str | None = None     # ardusub: a TOML file of parameters over ArduSub's defaults

    def __post_init__(self) -> None:
        if self.autopilot not in AUTOPILOTS:
            raise ConfigError(f"--autopilot must be one of {', '.join(AUTOPILOTS)}, got {self.autopilot!r}")
        if self.ardusub_params is not None and self.autopilot != "ardusub":
            raise ConfigError("--ardusub-params needs --autopilot ardusub")
        for name in ("retry_ms", "timeout_ms", "loss_s", "connect_timeout_s", "gcs_rate_hz"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ConfigError(f"--{name.replace('_', '-')} must be positive, got {value}")
        if self.max_retries < 0:
            raise ConfigError(f"--max-retries must be >= 0, got {self.max_retries}")

    @property
    def realtime(self) -> bool:
        return self.realtime_factor is not None

    @property
    def pacing(self) -> float | None:
        """The factor the master paces the plant at: an emulated ArduSub is never lockstepped
        (wall time x 1 unless --realtime says otherwise)."""
        if self.autopilot == "ardusub" and self.realtime_factor is None:
            return 1.0
        return self.realtime_factor

    def to_json(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        del data["realtime_factor"]
        data["origin"] = None if self.origin is None else list(self.origin)
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any], realtime_factor: float | None) -> "VehicleOptions":
        from .messages import GeoOrigin

        origin = data.get("origin")
        return cls(**(data | {"origin": None if origin is None else GeoOrigin(*origin)}),
                   realtime_factor=realtime_factor)


AUTOPILOTS = ("generic", "ardusub")
ARDUSUB_INPUTS = ("manual_control", "rc_passthrough")


@dataclasses.dataclass(frozen=True)
class StationOptions:
    """The controller side on ArduSub's terms (`sqs-cosim controller --autopilot ardusub`)."""

    input: str = "manual_control"        # or "rc_passthrough"
    gain: float = 0.5                    # the joystick gain the vehicle is expected to report (PilotGain)
    stale_ms: float = 300.0              # vehicle time a state may age (and wall time / factor it may be silent)
    connect_timeout_s: float = 30.0      # for the vehicle's heartbeat, parameters, streams
    realtime_factor: float = 1.0         # the vehicle's pace (the run's --realtime): heartbeats and silence are judged at it

    def __post_init__(self) -> None:
        if self.input not in ARDUSUB_INPUTS:
            raise ConfigError(f"--ardusub-input must be one of {', '.join(ARDUSUB_INPUTS)}, got {self.input!r}")
        if not 0.1 <= self.gain <= 1.0:
            raise ConfigError(f"--ardusub-gain must be within ArduSub's 0.1..1, got {self.gain}")
        for name in ("stale_ms", "connect_timeout_s", "realtime_factor"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"--{name.replace('_', '-')} must be positive, got {getattr(self, name)}")

    def to_json(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        del data["realtime_factor"]  # the run's (`RunOptions`), as the vehicle's
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any], realtime_factor: float | None) -> "StationOptions":
        return cls(**data, **({} if realtime_factor is None else {"realtime_factor": realtime_factor}))


def write_port_file(path: str, link: Link) -> None:
    """The actual local endpoint (port 0 = chosen by the kernel), written atomically, so a
    launcher learns the port without guessing one."""
    host, port = link.transport.local_address[:2]
    tmp = f"{path}.tmp"
    with open(tmp, "w", encoding="utf-8") as handle:
        handle.write(f"{host}:{port}\n")
    os.replace(tmp, path)
