"""The parameter file ArduSub SITL loads for our vehicle behind its JSON physics link
(`sqs-cosim ardusub-params`, for sim_vehicle.py / the ardusub binary's --defaults FILE).

Written from the same vehicle file the station holds the vehicle to (its [ardusub] table:
FRAME_CONFIG, MOT_n_DIRECTION; `station.ArduSubStation._check_params`), so the two cannot
disagree: tests/test_sitl_params.py runs the station's check on exactly what is written.

    FRAME_CONFIG          the table's frame (2: vectored 6DOF, the Heavy's)
    MOT_n_DIRECTION       the table's: ArduSub applies them in its mixer, as on the vehicle
    SERVOn_FUNCTION       outputs 1..8: the motors 33..40 for manual_control, RCIN9..16
                          (59..66) for rc_passthrough (docs/ardusub.md)
    SIM_RATE_HZ           SITL's frame rate, the plant's step (`bridge.sitl.wire`): whole
                          microseconds, 400 Hz (ArduSub's main loop) by default

The home altitude is not a parameter: SITL takes it on its command line (--custom-location, --home),
and it must be 0 for ArduSub's water barometer (`bridge.sitl.wire.sitl_water_pressure_pa`); the
file's header says so. Parameter file syntax: NAME VALUE per line, '#' starts a comment (as in
ArduPilot's Tools/autotest/default_params/*.parm).
"""

from __future__ import annotations

from ...errors import ConfigError
from ...vehicle.params import VehicleParams
from ..sitl.wire import DEFAULT_FRAME_RATE_HZ, HOME_ALTITUDE_M, frame_period_us, rate_not_whole_us
from .constants import servo_motor, servo_rcin
from .params import vehicle_setup
from .table import require_ardusub_table

INPUTS = ("manual_control", "rc_passthrough")


def sitl_parameters(vehicle: VehicleParams, input: str = "manual_control",
                    frame_rate_hz: float = DEFAULT_FRAME_RATE_HZ) -> dict[str, float]:
    """Name -> value of what ArduSub SITL needs for this vehicle, in the file's order."""
    motors = require_ardusub_table(vehicle)
    if input not in INPUTS:
        raise ConfigError(f"--ardusub-input must be one of {', '.join(INPUTS)}, got {input!r}")
    if frame_period_us(frame_rate_hz) is None:
        raise ConfigError(rate_not_whole_us(frame_rate_hz, "--sitl-rate"))
    params = vehicle_setup(motors)  # FRAME_CONFIG and MOT_n_DIRECTION: the emulation's setup too
    for n in range(1, len(motors.motor_direction) + 1):
        params[f"SERVO{n}_FUNCTION"] = servo_motor(n) if input == "manual_control" else servo_rcin(8 + n)
    params["SIM_RATE_HZ"] = frame_rate_hz
    return params


def _value(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def parm_text(vehicle: VehicleParams, vehicle_origin: str, input: str = "manual_control",
              frame_rate_hz: float = DEFAULT_FRAME_RATE_HZ) -> str:
    """The .parm file's text: a header saying how to use it, then NAME VALUE lines."""
    params = sitl_parameters(vehicle, input, frame_rate_hz)
    lines = [
        f"# ArduSub SITL parameters for {vehicle.name}, behind sqs-cosim's JSON physics link",
        f"# written by sqs-cosim ardusub-params from {vehicle_origin}, for the station's {input} input;",
        "# do not edit by hand,",
        "# write it again from the vehicle file.",
        f"# Start the plant: sqs-cosim plant --sitl ardupilot --sitl-rate {_value(frame_rate_hz)}",
        "# Start SITL with home at altitude 0 (its water barometer reads depth = home altitude - down):",
        f"#   sim_vehicle.py -v ArduSub --model JSON --add-param-file=FILE "
        f"--custom-location=LAT,LON,{_value(HOME_ALTITUDE_M)},HEADING",
        f"#   (or the binary: ardusub --model JSON:127.0.0.1 --defaults FILE --home LAT,LON,{_value(HOME_ALTITUDE_M)},"
        "HEADING)",
    ]
    lines += [f"{name} {_value(value)}" for name, value in params.items()]
    return "\n".join(lines) + "\n"


def read_parm(text: str) -> dict[str, float]:
    """NAME VALUE lines of a .parm text (comments and blank lines skipped), as SITL reads them."""
    params: dict[str, float] = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, value = line.replace(",", " ").split()[:2]
        params[name] = float(value)
    return params
