"""Typed options of the two sides of the link, shared by `sqs-cosim plant`, `sqs-cosim
controller` and the launcher of `sqs-cosim run` (the CLI builds them, nothing here parses
arguments)."""

from __future__ import annotations

import dataclasses
import os

from ..errors import ConfigError
from .link import Link
from .signing import load_key
from .tlog import TlogWriter
from .transport import open_transport


@dataclasses.dataclass(frozen=True)
class LinkOptions:
    """One side's MAVLink endpoint, its ids and the peer it accepts, signing and tlog."""

    url: str
    system_id: int = 1
    component_id: int = 1
    peer_system_id: int = 1
    peer_component_id: int = 191
    signing_key_file: str | None = None
    link_id: int = 0
    tlog: str | None = None

    def open(self, heartbeat) -> Link:
        key = load_key(self.signing_key_file) if self.signing_key_file else None
        transport = open_transport(self.url)
        tlog = TlogWriter(self.tlog) if self.tlog else None
        return Link(transport, self.system_id, self.component_id, {(self.peer_system_id, self.peer_component_id)},
                    signing_key=key, link_id=self.link_id, tlog=tlog, heartbeat=heartbeat)


@dataclasses.dataclass(frozen=True)
class VehicleOptions:
    """The vehicle (plant) side's protocol settings."""

    realtime_factor: float | None = None  # None: lockstep; else paced at wall time x factor
    retry_ms: float = 50.0                # lockstep: re-send the state after this long
    max_retries: int = 100                # lockstep: re-sends of one state before the run stops
    timeout_ms: float | None = None       # real time: setpoint age before the failsafe (3 periods)
    loss_s: float = 3.0                   # real time: no setpoint for this long ends the run
    connect_timeout_s: float = 60.0
    gcs: str | None = None
    gcs_rate_hz: float = 10.0
    port_file: str | None = None

    def __post_init__(self) -> None:
        for name in ("retry_ms", "timeout_ms", "loss_s", "connect_timeout_s", "gcs_rate_hz", "realtime_factor"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                flag = "--realtime factor" if name == "realtime_factor" else f"--{name.replace('_', '-')}"
                raise ConfigError(f"{flag} must be positive, got {value}")
        if self.max_retries < 0:
            raise ConfigError(f"--max-retries must be >= 0, got {self.max_retries}")

    @property
    def realtime(self) -> bool:
        return self.realtime_factor is not None


def write_port_file(path: str, link: Link) -> None:
    """The actual local endpoint (port 0 = chosen by the kernel), written atomically, so a
    launcher learns the port without guessing one."""
    host, port = link.transport.local_address[:2]
    tmp = f"{path}.tmp"
    with open(tmp, "w", encoding="utf-8") as handle:
        handle.write(f"{host}:{port}\n")
    os.replace(tmp, path)
