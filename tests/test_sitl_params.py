"""`sqs-cosim ardusub-params`: the .parm file ArduSub SITL loads, written from the vehicle file
the station checks the vehicle against. The station's own check (`ArduSubStation._check_params`,
over PARAM_REQUEST_READ) accepts exactly what the file sets, for both inputs, and refuses it
with any of its vehicle-specific lines changed."""

from __future__ import annotations

import pytest
from test_ardusub_station import EXPERIMENT, VEHICLE, StationSide, VehicleSide

from sqs_cosim.bridge import messages
from sqs_cosim.bridge.ardusub.autopilot import EmulatedArduSub, VehicleState
from sqs_cosim.bridge.ardusub.params import DEFAULTS, EmulationSettings, Parameters
from sqs_cosim.bridge.ardusub.sitl_params import parm_text, read_parm, sitl_parameters
from sqs_cosim.bridge.ardusub.station import ArduSubStation
from sqs_cosim.bridge.options import StationOptions
from sqs_cosim.cli import main
from sqs_cosim.errors import AutopilotError
from sqs_cosim.run_setup import initial_state, make_controller, make_design


@pytest.fixture(scope="module")
def controller():
    return make_controller(EXPERIMENT, make_design(EXPERIMENT))


def _station_on(params: dict[str, float], input: str, controller) -> ArduSubStation:
    """The station against an emulated ArduSub holding ArduSub's defaults and `params` only
    (the SIM_* ones are SITL's own, which the emulation does not keep)."""
    kept = {name: value for name, value in params.items() if name in DEFAULTS}
    assert set(params) - set(kept) == {"SIM_RATE_HZ"}
    eta0, _ = initial_state(EXPERIMENT)
    state = VehicleState(tuple(eta0[:3]), tuple(eta0[3:6]), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    vehicle_link = VehicleSide()
    autopilot = EmulatedArduSub(vehicle_link, Parameters(kept), EmulationSettings(), VEHICLE.ardusub,
                                messages.DEFAULT_ORIGIN)
    link = StationSide(vehicle_link, autopilot, state)
    return ArduSubStation(link, controller, VEHICLE, StationOptions(connect_timeout_s=5.0, input=input), 1, 10_000,
                          EXPERIMENT.duration_s, log=lambda _: None)


@pytest.mark.parametrize("input", ["manual_control", "rc_passthrough"])
def test_the_station_accepts_exactly_what_the_file_sets(input, controller):
    params = read_parm(parm_text(VEHICLE, "test", input))
    assert params == sitl_parameters(VEHICLE, input)
    _station_on(params, input, controller)._check_params()  # no refusal
    # Each vehicle-specific line the station checks, changed, is refused.
    checked = ["FRAME_CONFIG"] + ([f"SERVO{n}_FUNCTION" for n in range(1, 9)] if input == "rc_passthrough"
                                  else [f"MOT_{n}_DIRECTION" for n in range(1, 9)])
    for name in checked:
        changed = dict(params, **{name: -params[name] if name.startswith("MOT_") else params[name] + 1})
        with pytest.raises(AutopilotError):
            _station_on(changed, input, controller)._check_params()


def test_the_file_carries_the_sitl_settings():
    text = parm_text(VEHICLE, "the packaged bluerov2_heavy")
    params = read_parm(text)
    assert params["SIM_RATE_HZ"] == 400 and params["FRAME_CONFIG"] == 2
    assert [params[f"SERVO{n}_FUNCTION"] for n in range(1, 9)] == list(range(33, 41))
    assert "--custom-location=LAT,LON,0,HEADING" in text  # home at altitude 0, for the water barometer


def test_the_command_writes_the_file(tmp_path, capsys):
    out = tmp_path / "bluerov2.parm"
    assert main(["ardusub-params", "--out", str(out), "--ardusub-input", "rc_passthrough", "--sitl-rate", "1000"]) == 0
    assert read_parm(out.read_text()) == sitl_parameters(VEHICLE, "rc_passthrough", 1000)
    assert main(["ardusub-params", "--sitl-rate", "1200"]) == 2
    assert capsys.readouterr().err.endswith(
        "sqs-cosim: error: --sitl-rate 1200 Hz is a frame of 833.333 us, which the plant cannot step in whole "
        "microseconds: choose a rate that divides 1000000 (SITL's SIM_RATE_HZ; 400 by default, as "
        "`sqs-cosim ardusub-params` writes it)\n")
