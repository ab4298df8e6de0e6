"""Telemetry logs (.tlog): every MAVLink packet a link sends or receives, each as an 8-byte
big-endian timestamp (µs since the Unix epoch) followed by the raw packet, the format
pymavlink's `mavlogdump.py` and ground stations read.

pymavlink's own `setup_logfile` records nothing on UDP links, hence this writer. Received
packets are logged once their framing and CRC hold, before the link's policy (ids,
signature, stamps) accepts or refuses them: the log shows what arrived.
"""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path

from ..errors import ConfigError

_STAMP = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: str | Path):
        self.path = Path(path)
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
        self._file.write(_STAMP.pack(int(time.time() * 1e6)) + packet)
        self.packets += 1

    def flush(self) -> None:
        if not self._file.closed:
            self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()
