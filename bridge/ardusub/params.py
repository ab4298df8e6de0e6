"""The parameters the emulated ArduSub keeps, with ArduSub's defaults, the vehicle's setup
over them, and a TOML file over that (`--ardusub-params FILE`).

Defaults as read at the ArduPilot sources: ArduSub/Parameters.cpp (FS_*, JS_*, FRAME_CONFIG),
ArduSub/config.h (FS_GCS_TIMEOUT_S 5), ArduSub's load_parameters (RC3_TRIM 1100),
libraries/AP_Motors/AP_Motors6DOF.cpp (MOT_n_DIRECTION 1), AP_MotorsMulticopter.cpp
(MOT_PWM_MIN/MAX, MOT_SPOOL_TIME 0.5), libraries/RC_Channel (RCn_MIN 1100, TRIM 1500, MAX 1900,
RC_OVERRIDE_TIME 3), libraries/GCS_MAVLink (SYSID_THISMAV 1, SYSID_MYGCS 255; ArduSub's SRn_*
stream rates, every one 0 in ArduSub/GCS_Mavlink.cpp), libraries/AP_Arming (ARMING_CHECK: RC,
voltage and battery, set by ArduSub). The names are the 4.5 series' (SYSID_MYGCS and
SYSID_THISMAV became MAV_GCS_SYSID and MAV_SYSID in 2025). SERVO1..8_FUNCTION are the motor
functions 33..40 that the frame assigns, SERVO9..16 disabled.

The vehicle's setup: FRAME_CONFIG = 2 (vectored 6DOF, the only frame emulated) and
MOT_n_DIRECTION from the vehicle file's [ardusub] table (what a BlueROV2's parameter file sets).

The file:

    [params]                 # any emulated parameter, by its ArduSub name
    SERVO1_FUNCTION = 59     # e.g. outputs 1..8 follow RCIN9..RCIN16 (RC passthrough)
    [emulation]
    sitl = false             # true: ArduSub SITL's behaviour (no pilot-input failsafe)
    position_estimate = true # false: no LOCAL_POSITION_NED / GLOBAL_POSITION_INT (no DVL)
"""

from __future__ import annotations

import dataclasses
import math
import struct
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from ...errors import ConfigError
from ...tomlfile import read_toml
from ...vehicle.params import ArduSubMotors
from .constants import N_RC_CHANNELS, N_SERVOS, servo_motor

INT8, INT16, INT32, REAL32 = (mavlink2.MAV_PARAM_TYPE_INT8, mavlink2.MAV_PARAM_TYPE_INT16,
                              mavlink2.MAV_PARAM_TYPE_INT32, mavlink2.MAV_PARAM_TYPE_REAL32)
_INT_RANGE = {INT8: (-128, 127), INT16: (-32768, 32767), INT32: (-2**31, 2**31 - 1)}
# A MAVLink system id is one byte: a value beyond it (an INT16 parameter takes it) would leave the
# vehicle deaf to every message addressed to it, so the emulation refuses it (ArduPilot's @Range).
_NAMED_RANGE = {"SYSID_THISMAV": (1, 255), "SYSID_MYGCS": (1, 255)}
STREAM_PARAMS = ("SR0_RAW_SENS", "SR0_EXT_STAT", "SR0_RC_CHAN", "SR0_RAW_CTRL", "SR0_POSITION",
                 "SR0_EXTRA1", "SR0_EXTRA2", "SR0_EXTRA3", "SR0_PARAMS")
FRAME_VECTORED = 1          # ArduSub's default FRAME_CONFIG (SUB_FRAME_VECTORED)
FRAME_VECTORED_6DOF = 2     # the Heavy's, and the only one emulated
ARMING_CHECK_ALL, ARMING_CHECK_RC = 1, 1 << 6
_FLOAT = struct.Struct("<f")
ARMING_CHECK_DEFAULT = (1 << 6) | (1 << 7) | (1 << 8)   # RC | VOLTAGE | BATTERY


def _table() -> dict[str, tuple[float, int]]:
    """name -> (ArduSub's default, MAV_PARAM_TYPE), in the order PARAM_REQUEST_LIST sends them."""
    table: dict[str, tuple[float, int]] = {
        "SYSID_THISMAV": (1, INT16), "SYSID_MYGCS": (255, INT16),
        "FRAME_CONFIG": (FRAME_VECTORED, INT8),
        "FS_PILOT_INPUT": (2, INT8), "FS_PILOT_TIMEOUT": (3.0, REAL32),
        "FS_GCS_ENABLE": (2, INT8), "FS_GCS_TIMEOUT": (5.0, REAL32),
        "JS_GAIN_DEFAULT": (0.5, REAL32), "JS_GAIN_MAX": (1.0, REAL32), "JS_GAIN_MIN": (0.25, REAL32),
        "JS_GAIN_STEPS": (4, INT8), "JS_THR_GAIN": (1.0, REAL32),
        "ARMING_CHECK": (ARMING_CHECK_DEFAULT, INT32),
        "MOT_PWM_MIN": (1100, INT16), "MOT_PWM_MAX": (1900, INT16), "MOT_SPOOL_TIME": (0.5, REAL32),
        "RC_OVERRIDE_TIME": (3.0, REAL32), "BARO_SPEC_GRAV": (1.0, REAL32),
    }
    table |= {f"MOT_{n}_DIRECTION": (1, INT8) for n in range(1, 9)}
    for n in range(1, N_RC_CHANNELS + 1):
        table |= {f"RC{n}_MIN": (1100, INT16), f"RC{n}_TRIM": (1100 if n == 3 else 1500, INT16),
                  f"RC{n}_MAX": (1900, INT16), f"RC{n}_REVERSED": (0, INT8)}
    for n in range(1, N_SERVOS + 1):
        table |= {f"SERVO{n}_FUNCTION": (servo_motor(n) if n <= 8 else 0, INT16),
                  f"SERVO{n}_MIN": (1100, INT16), f"SERVO{n}_TRIM": (1500, INT16), f"SERVO{n}_MAX": (1900, INT16)}
    table |= {name: (0, INT16) for name in STREAM_PARAMS}
    return table


DEFAULTS = _table()


@dataclasses.dataclass(frozen=True)
class EmulationSettings:
    """What is the emulation's, not ArduSub's (the file's [emulation] table)."""

    sitl: bool = False               # ArduSub SITL: the pilot-input failsafe compiled out
    position_estimate: bool = True   # a horizontal position estimate (DVL, positioning): LOCAL_POSITION_NED flows


class Parameters:
    """The parameter store: values by name, in a fixed order (PARAM_VALUE's param_index)."""

    def __init__(self, values: dict[str, float] | None = None):
        self._types = {name: kind for name, (_, kind) in DEFAULTS.items()}
        self._values = {name: float(default) for name, (default, _) in DEFAULTS.items()}
        self.names = list(DEFAULTS)
        self._index = {name: i for i, name in enumerate(self.names)}
        for name, value in (values or {}).items():
            ok, _ = self.set(name, value)
            if not ok:
                raise ConfigError(f"parameter {name} = {value!r} is out of the range of its type")

    def __contains__(self, name: str) -> bool:
        return name in self._values

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def integer(self, name: str) -> int:
        return int(self._values[name])

    def type_of(self, name: str) -> int:
        return self._types[name]

    def index(self, name: str) -> int:
        return self._index[name]

    def set(self, name: str, value: float) -> tuple[bool, float]:
        """PARAM_SET semantics: an integer parameter takes the value truncated (a C cast); a
        value that is not finite or beyond its type's range is refused. (accepted, value now)."""
        kind = self._types[name]
        value = float(value)
        if not math.isfinite(value):
            return False, self._values[name]
        if kind in _INT_RANGE:
            low, high = _NAMED_RANGE.get(name, _INT_RANGE[kind])
            value = float(math.trunc(value))
            if not low <= value <= high:
                return False, self._values[name]
        else:
            try:
                value = _f32(value)
            except OverflowError:  # beyond float32
                return False, self._values[name]
        self._values[name] = value
        return True, value

    def as_dict(self) -> dict[str, float]:
        return dict(self._values)


def _f32(value: float) -> float:
    return _FLOAT.unpack(_FLOAT.pack(value))[0]


def vehicle_setup(motors: ArduSubMotors) -> dict[str, float]:
    """The parameters a vehicle's setup changes from ArduSub's defaults."""
    setup = {"FRAME_CONFIG": float(motors.frame_config)}
    setup |= {f"MOT_{n}_DIRECTION": float(d) for n, d in enumerate(motors.motor_direction, start=1)}
    return setup


def load_parameters(motors: ArduSubMotors, file: str | Path | None = None) -> tuple[Parameters, EmulationSettings]:
    """ArduSub's defaults, the vehicle's setup, then the file's [params] and [emulation]."""
    values = vehicle_setup(motors)
    settings = EmulationSettings()
    if file is not None:
        what = "ArduSub parameter file"
        data = read_toml(file, what)
        for table in data:
            if table not in ("params", "emulation"):
                raise ConfigError(f"{what} {file}: unknown table [{table}]; expected [params] and [emulation]")
        for name, value in (data.get("params") or {}).items():
            if name not in DEFAULTS:
                raise ConfigError(f"{what} {file}: [params] {name} is not a parameter the emulation keeps "
                                  "(docs/ardusub.md lists them)")
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"{what} {file}: [params] {name} must be a finite number, got {value!r}")
            values[name] = float(value)
        emulation = data.get("emulation") or {}
        fields = {f.name for f in dataclasses.fields(EmulationSettings)}
        for key, value in emulation.items():
            if key not in fields:
                raise ConfigError(f"{what} {file}: unknown key [emulation] {key}; expected one of "
                                  f"{', '.join(sorted(fields))}")
            if not isinstance(value, bool):
                raise ConfigError(f"{what} {file}: [emulation] {key} must be true or false, got {value!r}")
        settings = EmulationSettings(**emulation)
    params = Parameters(values)
    if params.integer("FRAME_CONFIG") != FRAME_VECTORED_6DOF:
        raise ConfigError(f"FRAME_CONFIG = {params.integer('FRAME_CONFIG')}: the emulation mixes only "
                          f"FRAME_CONFIG {FRAME_VECTORED_6DOF} (vectored 6DOF)")
    return params, settings


def param_id(name: str) -> bytes:
    """PARAM_VALUE's param_id: 16 chars, NUL-padded (not terminated when 16 long)."""
    return name.encode("ascii")[:16]
