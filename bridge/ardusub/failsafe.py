"""ArduSub's pilot-input and ground-station failsafes (ArduSub/failsafe.cpp, ArduSub/Sub.cpp).

Pilot input (`failsafe_pilot_input_check`, 50 Hz): FS_PILOT_INPUT 0 disabled, 1 warn, 2 disarm
(the default). When no MANUAL_CONTROL or RC_CHANNELS_OVERRIDE from the GCS has come for
FS_PILOT_TIMEOUT (3 s), once: STATUSTEXT CRITICAL "Lost manual control", the pilot axes RC1..6
set to their trims (`set_neutral_controls`), and with 2 a disarm. The flag clears at the next
input. On hardware it starts set (the Sub constructor), so a vehicle nobody drives reports
CRITICAL; SITL builds compile the whole check out and start it clear.

GCS (`failsafe_gcs_check`, 3.3 Hz): FS_GCS_ENABLE 0 disabled, 1 warn, 2 disarm (the default),
3 depth hold, 4 surface. Fed by HEARTBEAT and accepted MANUAL_CONTROL from SYSID_MYGCS. Never
fires if no GCS has been seen. Past FS_GCS_TIMEOUT (5 s): STATUSTEXT WARNING "MYGCS: 255,
heartbeat lost" every 30 s, and, once and only while armed, the action. Depth hold and surface
are modes this emulation does not have, so they fail and ArduSub's fallback applies: disarm.
"""

from __future__ import annotations

import dataclasses

from .constants import GCS_WARN_PERIOD_MS, TEXT_GCS_LOST, TEXT_LOST_MANUAL_CONTROL

FS_PILOT_DISABLED, FS_PILOT_WARN, FS_PILOT_DISARM = 0, 1, 2
FS_GCS_DISABLED, FS_GCS_WARN, FS_GCS_DISARM, FS_GCS_HOLD, FS_GCS_SURFACE = 0, 1, 2, 3, 4


@dataclasses.dataclass(frozen=True)
class Action:
    """What a failsafe check asks of the autopilot."""

    text: str | None = None       # a STATUSTEXT
    severity: int = 0
    neutral: bool = False         # set_neutral_controls()
    disarm: bool = False
    mode: str | None = None       # a mode change it tries first (depth hold, surface)
    event: str | None = None      # the failsafe event, for the run's summary


class PilotInputFailsafe:
    def __init__(self, sitl: bool = False):
        self.sitl = sitl
        self.triggered = not sitl   # Sub::Sub(): failsafe.pilot_input = true, except in SITL
        self.last_input_ms = 0

    def input_seen(self, now_ms: int) -> None:
        self.last_input_ms = now_ms

    def check(self, now_ms: int, action: int, timeout_s: float) -> Action | None:
        if self.sitl:
            return None  # #if CONFIG_HAL_BOARD != HAL_BOARD_SITL
        if action == FS_PILOT_DISABLED:
            self.triggered = False
            return None
        if now_ms < self.last_input_ms + timeout_s * 1000.0:
            self.triggered = False
            return None
        if self.triggered:
            return None  # only act once
        self.triggered = True
        return Action(text=TEXT_LOST_MANUAL_CONTROL, severity=2, neutral=True, disarm=action == FS_PILOT_DISARM,
                      event="pilot_input")


class GcsFailsafe:
    def __init__(self):
        self.triggered = False
        self.last_seen_ms = 0       # 0: never seen a GCS
        self.last_warn_ms = 0

    def gcs_seen(self, now_ms: int) -> None:
        self.last_seen_ms = max(now_ms, 1)

    def check(self, now_ms: int, action: int, timeout_s: float, armed: bool, gcs_sysid: int) -> Action | None:
        if action == FS_GCS_DISABLED or self.last_seen_ms == 0:
            return None
        if now_ms - self.last_seen_ms < int(min(max(timeout_s * 1000.0, 0.0), 2**32 - 1)):
            self.triggered = False
            return None
        text = None
        if now_ms - self.last_warn_ms > GCS_WARN_PERIOD_MS:
            self.last_warn_ms = now_ms
            text = TEXT_GCS_LOST.format(sysid=gcs_sysid)
        if self.triggered or not armed:
            return Action(text=text, severity=4) if text else None
        self.triggered = True
        mode = {FS_GCS_HOLD: "ALT_HOLD", FS_GCS_SURFACE: "SURFACE"}.get(action)
        return Action(text=text, severity=4, disarm=action == FS_GCS_DISARM, mode=mode, event="gcs")
