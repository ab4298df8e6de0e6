"""summary.json's `sitl` section (`cosim.summary_schema`): what the plant behind ArduPilot
SITL's JSON physics link served and refused (`SitlJsonMode.finish`)."""

from __future__ import annotations

from ...cosim.summary_schema import ARDUSUB, SITL_JSON, Key, Section
from .wire import MALFORMED_KINDS

_S = frozenset({SITL_JSON, ARDUSUB})  # ArduSub's `run`: the plant behind SITL's link (the emulation's or the binary)


def _count(name: str, meaning: str) -> Key:
    return Key(name, "integer", "", meaning, modes=_S)


SITL_FIELDS = (
    Key("bind", "string", "", "the address the server listened on (loopback unless --bind)", modes=_S),
    Key("port", "integer", "", "its UDP port (SITL sends to 9002 by default)", modes=_S),
    Key("frame_rate_hz", "number", "Hz", "the plant's frame rate (--sitl-rate): each new frame steps it 1/frame_rate",
        modes=_S),
    Key("frame_period_us", "integer", "us", "the step of one frame, whole microseconds", modes=_S),
    Key("sitl_frame_rate_hz", "array|null", "Hz", "the lowest and highest frame_rate SITL's packets carried "
        "(its rate_hz, which it re-tunes to our timestamps); null before any frame", modes=_S),
    _count("frames", "new frames, each one step of the plant and one reply"),
    _count("frames_32", "of them, 32-channel packets (magic 29569)"),
    _count("resends", "frames SITL sent again (the same frame_count), answered with the same reply, no step"),
    _count("missed_frames", "frame counts skipped (a frame SITL counted that never came)"),
    _count("after_run_frames", "frames answered after the duration, the plant held at its end state (SITL's "
           "ground station disarms the vehicle then)"),
    _count("rate_mismatches", "frames whose frame_rate was more than 1 Hz from ours (stepped at ours all the same)"),
    Key("restarts", "array", "", "SITL restarts (its frame_count went back): t_s of the run, frame_count before "
        "and after; the plant went back to its initial state at each", modes=_S),
    Key("malformed", "object", "", "datagrams that were not servo packets, ignored: by kind",
        modes=_S, fields=tuple(_count(kind, f"datagrams refused as {kind.replace('_', ' ')}")
                               for kind in MALFORMED_KINDS)),
    _count("senders", "source addresses frames came from (each reply goes to its frame's sender)"),
    Key("acceleration", "string", "", "where imu.accel_body came from: \"plant\" (our FMU's specific force, from "
        "the dynamics) or \"finite_difference\" (of the NED velocity over one frame)", modes=_S),
    Key("acceleration_lag_s", "number", "s", "the lag of that acceleration: 0 from the plant, half a frame from "
        "the finite difference", modes=_S),
    Key("home_altitude_m", "number", "m", "the home altitude SITL must be started with (0: the water barometer "
        "reads depth = position.down)", modes=_S),
)

SITL_SECTION = Section("sitl", "SitlJsonMode.finish (bridge/sitl/server.py)", (
    Key("sitl", "object", "", "ArduPilot SITL's JSON physics link: frames served, resends, restarts, refusals",
        modes=_S, when=frozenset({"finished", "sitl"}), fields=SITL_FIELDS),
))
