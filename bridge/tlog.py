"""Telemetry logs (.tlog): every MAVLink packet a link sends or receives, each as an 8-byte
big-endian timestamp (µs since the Unix epoch) followed by the raw packet, the format
pymavlink's `mavlogdump.py` and ground stations read.

pymavlink's own `setup_logfile` records nothing on UDP links, hence this writer. Received
packets are logged once their framing and CRC hold, before the link's policy (ids,
signature, stamps) accepts or refuses them: the log shows what arrived.

The stamp is the wall clock (`--tlog-time wall`, the default: when the packet went out or
came in), or the simulated time (`--tlog-time sim`): a record that carries a time of its own
is stamped with it (`time_usec`: ODOMETRY, HIL_ACTUATOR_CONTROLS, the diagnostics;
`time_boot_ms`: ArduSub's telemetry, the vehicle's clock, which runs with the simulation from
the arming on), and one that carries none (HEARTBEAT, COMMAND_LONG, ...) with the last such
time written before it (0 before any). A lockstep run then reads as long as it simulated,
not as long as it took, and its records read back with the sim time of each
(tests/test_tlog_time.py).
"""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from ..errors import ConfigError

_STAMP = struct.Struct(">Q")
WALL, SIM = "wall", "sim"
TIME_BASES = (WALL, SIM)  # --tlog-time


def record_time_us(message) -> int | None:
    """The simulated time a MAVLink message carries itself, in us (None: none)."""
    value = getattr(message, "time_usec", None)
    if value is not None:
        return int(value)
    value = getattr(message, "time_boot_ms", None)
    return None if value is None else int(value) * 1000


class TlogWriter:
    def __init__(self, path: str | Path, time_base: str = WALL):
        if time_base not in TIME_BASES:
            raise ConfigError(f"--tlog-time {time_base!r}: choose one of {', '.join(TIME_BASES)}")
        self.path = Path(path)
        self.time_base = time_base
        self._sim_us = 0
        self._decoder = mavlink2.MAVLink(None) if time_base == SIM else None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # 0600: a tlog of a signed link holds signed packets that an attacker could replay.
            descriptor = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        except OSError as exc:
            raise ConfigError(f"--tlog {self.path} cannot be written: {exc.strerror}") from None
        os.fchmod(descriptor, 0o600)  # also when the file existed with wider permissions
        self._file = os.fdopen(descriptor, "wb", buffering=1 << 16)
        self.packets = 0

    def write(self, packet: bytes) -> None:
        self._file.write(_STAMP.pack(self._stamp_us(packet)) + packet)
        self.packets += 1

    def _stamp_us(self, packet: bytes) -> int:
        if self._decoder is None:
            return int(time.time() * 1e6)
        try:
            own = record_time_us(self._decoder.decode(bytearray(packet)))
        except Exception:  # noqa: BLE001 - pymavlink raises bare MAVErrors: a packet it cannot read has no time
            own = None
        if own is not None:
            self._sim_us = own
        return self._sim_us

    def flush(self) -> None:
        if not self._file.closed:
            self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()
