"""ArduSub's RC input without a receiver: what MANUAL_CONTROL and RC_CHANNELS_OVERRIDE set,
and the radio_in the rest of the autopilot reads.

Read at libraries/RC_Channel/RC_Channels.cpp and RC_Channel.cpp (`set_override`,
`has_override`, `RC_Channel::update`, `read_input`) and libraries/GCS_MAVLink/GCS_Common.cpp
(`handle_rc_channels_override`). An override is a value with a time; it counts while it is
non-zero and younger than RC_OVERRIDE_TIME (3 s by default). `read_input` (50 Hz) copies the
live overrides into radio_in. With no RC receiver, a channel whose override has expired or was
released keeps its last radio_in: nothing else writes it (this last point is inferred from
RC_Channel::update, which returns without touching radio_in when there is neither an override
nor a receiver; not seen on a running ArduSub). So a passthrough thruster holds the last PWM
it was given, which is why the controller sends 1500 before it releases the channels.
"""

from __future__ import annotations

from .constants import N_RC_CHANNELS, RC_IGNORE, RC_RELEASE


class RcChannels:
    """RC1..RC18 (index = channel - 1)."""

    def __init__(self, override_timeout_ms: float = 3000.0):
        self.override_timeout_ms = override_timeout_ms
        self.radio_in = [0] * N_RC_CHANNELS
        self._override = [0] * N_RC_CHANNELS
        self._override_ms = [0] * N_RC_CHANNELS

    def set_override(self, index: int, value: int, now_ms: int) -> None:
        """RC_Channels::set_override: 0 clears the channel's override."""
        self._override[index] = int(value)
        self._override_ms[index] = now_ms

    def has_override(self, index: int, now_ms: int) -> bool:
        return self._override[index] > 0 and now_ms - self._override_ms[index] < self.override_timeout_ms

    def override_from_message(self, values, now_ms: int) -> int:
        """The channels of an RC_CHANNELS_OVERRIDE (chan1_raw..chan18_raw); how many it set or released."""
        changed = 0
        for index, value in enumerate(values[:N_RC_CHANNELS]):
            if index < 8:
                if value == RC_IGNORE:
                    continue
            elif value in (0, RC_IGNORE):
                continue
            elif value == RC_RELEASE:
                value = 0
            self.set_override(index, value, now_ms)
            changed += 1
        return changed

    def read_input(self, now_ms: int) -> None:
        """rc().read_input(): live overrides into radio_in; the rest keep their value (no receiver)."""
        for index in range(N_RC_CHANNELS):
            if self.has_override(index, now_ms):
                self.radio_in[index] = self._override[index]

    def set_radio_in(self, index: int, value: int) -> None:
        self.radio_in[index] = int(value)

    def live_overrides(self, now_ms: int) -> list[int]:
        """1-based channels with a live override."""
        return [i + 1 for i in range(N_RC_CHANNELS) if self.has_override(i, now_ms)]
