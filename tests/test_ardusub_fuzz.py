"""Property-based fuzz of the emulated ArduSub's message handling (hypothesis, issue #27): every
message type it accepts, with field values drawn to the edges of their MAVLink types (NaN,
inf, 3.4e38, the integer limits), sent over real loopback sockets from a ground station, on an
unsigned link and on a signed one (the station holding the key, an attacker not). Invariants:
no message raises; the thruster commands stay finite within [-1, 1]; an unsigned attacker
moves nothing on a signed link; and after every batch the vehicle still answers a parameter
read, so one bad packet never stops it."""

from __future__ import annotations

import math
import os
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from sqs_cosim.bridge.ardusub.autopilot import EmulatedArduSub, VehicleState
from sqs_cosim.bridge.ardusub.params import load_parameters
from sqs_cosim.bridge.fastpath import c_string
from sqs_cosim.bridge.link import Link
from sqs_cosim.bridge.messages import DEFAULT_ORIGIN
from sqs_cosim.bridge.transport import open_transport
from sqs_cosim.vehicle.vehicle_file import load_vehicle

EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "300"))
KEY = bytes(range(32))
GCS_IDS = (255, 190)  # SYSID_MYGCS's default: the one station ArduSub takes pilot input from
STATE = VehicleState((1.0, 2.0, 3.0), (0.01, -0.02, 3.5), (0.2, 0.1, -0.05), (0.001, 0.002, 0.003))

FLOATS = st.one_of(st.sampled_from((math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 0.0, 1.0, 2.0, -1.0,
                                    21196.0, 1e9)),
                   st.floats(width=32, allow_nan=True, allow_infinity=True))


def ints(bits: int, signed: bool = False):
    low, high = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
    return st.one_of(st.sampled_from((low, high, 0, 1)), st.integers(low, high))


TARGET = st.sampled_from((1, 0, 255))
COMMANDS = st.one_of(st.sampled_from((mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, mavlink2.MAV_CMD_DO_SET_MODE,
                                      mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL,
                                      mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAV_CMD_GET_HOME_POSITION,
                                      mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES)), ints(16))
PARAM_IDS = st.one_of(st.sampled_from(("FRAME_CONFIG", "SYSID_MYGCS", "SYSID_THISMAV", "JS_GAIN_DEFAULT",
                                       "RC_OVERRIDE_TIME", "SR0_EXTRA1", "MOT_1_DIRECTION", "SERVO1_FUNCTION",
                                       "MOT_SPOOL_TIME", "")),
                      st.text(st.characters(min_codepoint=1, max_codepoint=127), max_size=16))

# Every message type the emulated ArduSub handles, each field drawn over its MAVLink type.
MESSAGES = st.one_of(
    st.builds(mavlink2.MAVLink_heartbeat_message, ints(8), ints(8), ints(8), ints(32), ints(8), ints(8)),
    st.builds(mavlink2.MAVLink_manual_control_message, TARGET, ints(16, True), ints(16, True), ints(16, True),
              ints(16, True), ints(16)),
    st.builds(lambda target, chans: mavlink2.MAVLink_rc_channels_override_message(target, 1, *chans),
              TARGET, st.lists(ints(16), min_size=18, max_size=18)),
    st.builds(lambda target, command, params: mavlink2.MAVLink_command_long_message(target, 1, command, 0, *params),
              TARGET, COMMANDS, st.lists(FLOATS, min_size=7, max_size=7)),
    st.builds(lambda target, command, p, x, y, z: mavlink2.MAVLink_command_int_message(
        target, 1, 0, command, 0, 0, *p, x, y, z), TARGET, COMMANDS, st.lists(FLOATS, min_size=4, max_size=4),
        ints(32, True), ints(32, True), FLOATS),
    st.builds(mavlink2.MAVLink_set_mode_message, TARGET, ints(8), ints(32)),
    st.builds(lambda target: mavlink2.MAVLink_param_request_list_message(target, 1), TARGET),
    st.builds(lambda target, name, index: mavlink2.MAVLink_param_request_read_message(
        target, 1, name.encode(), index), TARGET, PARAM_IDS, ints(16, True)),
    st.builds(lambda target, name, value, kind: mavlink2.MAVLink_param_set_message(
        target, 1, name.encode(), value, kind), TARGET, PARAM_IDS, FLOATS, ints(8)),
    st.builds(mavlink2.MAVLink_request_data_stream_message, TARGET, ints(8), ints(8), ints(16), ints(8)),
)


class Bench:
    """An emulated ArduSub on a real link bound to loopback, a station linked to it (holding the
    key when `signed`), and an attacker sending unsigned from another address."""

    def __init__(self, signed: bool):
        motors = load_vehicle().ardusub
        params, emulation = load_parameters(motors)
        key = KEY if signed else None
        self.vehicle_link = Link(open_transport("udp:127.0.0.1:0"), 1, 1, None, signing_key=key, link_id=1,
                                 log=lambda text: None)
        host, port = self.vehicle_link.transport.local_address[:2]
        # Both hear every sender: a fuzzed PARAM_SET may give the vehicle another SYSID_THISMAV.
        self.station = Link(open_transport(f"udpout:{host}:{port}"), *GCS_IDS, None, signing_key=key, link_id=2,
                            log=lambda text: None)
        self.attacker = Link(open_transport(f"udpout:{host}:{port}"), *GCS_IDS, None, log=lambda text: None)
        self.autopilot = EmulatedArduSub(self.vehicle_link, params, emulation, motors, DEFAULT_ORIGIN)
        self.now_ms = 0
        self.autopilot.tick(self.now_ms, STATE)

    def tick(self) -> list[float]:
        self.now_ms += 10
        time.sleep(0.002)  # the datagrams cross loopback
        return self.autopilot.tick(self.now_ms, STATE)

    def still_answers(self) -> bool:
        """A PARAM_REQUEST_READ from the station is answered with the parameter's value. On an
        unsigned link the answer goes to whichever address the vehicle follows (the attacker's,
        if it spoke first: ArduSub's rule for a listening port), so both are read."""
        for link in (self.station, self.attacker):
            link.receive(0.0)  # what the storm made the vehicle send
        self.station.send(mavlink2.MAVLink_param_request_read_message(self.autopilot.sysid, 1, b"SYSID_THISMAV", -1))
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            self.tick()
            for link in (self.station, self.attacker):
                for message, _ in link.receive(0.005):
                    if message.get_type() == "PARAM_VALUE" and c_string(message.param_id) == "SYSID_THISMAV":
                        return True
        return False

    def close(self) -> None:
        for link in (self.vehicle_link, self.station, self.attacker):
            link.close()


@pytest.fixture(params=[False, True], ids=["unsigned", "signed"])
def bench(request):
    made = Bench(signed=request.param)
    yield made
    made.close()


def _check_outputs(commands: list[float]) -> None:
    assert all(math.isfinite(c) and -1.0 <= c <= 1.0 for c in commands), commands


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])
@given(batch=st.lists(MESSAGES, min_size=1, max_size=8))
def test_no_packet_stops_the_emulated_ardusub(bench, batch):
    signed = bench.vehicle_link.signed
    before = bench.autopilot.counters.commands + bench.autopilot.counters.params_set
    for message in batch:
        assert bench.attacker.send(message)
    _check_outputs(bench.tick())
    if signed:  # the attacker's unsigned packets moved nothing
        assert bench.autopilot.counters.commands + bench.autopilot.counters.params_set == before
    for message in batch:
        assert bench.station.send(message)
    _check_outputs(bench.tick())
    _check_outputs(bench.tick())
    assert bench.still_answers()


# -- the station's side: every message type it takes from the vehicle -------------------------

VEHICLE_MESSAGES = st.one_of(
    st.builds(mavlink2.MAVLink_heartbeat_message, ints(8), ints(8), ints(8), ints(32), ints(8), ints(8)),
    st.builds(mavlink2.MAVLink_attitude_message, ints(32), FLOATS, FLOATS, FLOATS, FLOATS, FLOATS, FLOATS),
    st.builds(mavlink2.MAVLink_local_position_ned_message, ints(32), FLOATS, FLOATS, FLOATS, FLOATS, FLOATS, FLOATS),
    st.builds(mavlink2.MAVLink_command_ack_message, ints(16), ints(8)),
    st.builds(lambda name, value, kind, count, index: mavlink2.MAVLink_param_value_message(
        name.encode(), value, kind, count, index), PARAM_IDS, FLOATS, ints(8), ints(16), ints(16)),
    st.builds(lambda name, value, ms: mavlink2.MAVLink_named_value_float_message(ms, name.encode(), value),
              st.one_of(st.just("PilotGain"), PARAM_IDS.map(lambda s: s[:10])), FLOATS, ints(32)),
    st.builds(lambda severity, text: mavlink2.MAVLink_statustext_message(severity, text.encode()[:50]),
              ints(8), st.text(max_size=60)),
)


class StationBench:
    """The station (the controller on ArduSub's terms) on a real link bound to loopback, a
    vehicle linked to it (holding the key when `signed`), and an attacker sending unsigned."""

    def __init__(self, signed: bool):
        from sqs_cosim.bridge.ardusub.station import ArduSubStation
        from sqs_cosim.bridge.options import StationOptions
        from sqs_cosim.experiment import load_experiment
        from sqs_cosim.run_setup import make_controller, make_design

        experiment = load_experiment().with_changes(duration_s=5.0)
        key = KEY if signed else None
        self.station_link = Link(open_transport("udp:127.0.0.1:0"), *GCS_IDS, {(1, 1)}, signing_key=key, link_id=2,
                                 log=lambda text: None)
        host, port = self.station_link.transport.local_address[:2]
        self.vehicle = Link(open_transport(f"udpout:{host}:{port}"), 1, 1, None, signing_key=key, link_id=1,
                            log=lambda text: None)
        self.attacker = Link(open_transport(f"udpout:{host}:{port}"), 1, 1, None, log=lambda text: None)
        self.station = ArduSubStation(self.station_link, make_controller(experiment, make_design(experiment)),
                                      experiment.vehicle(), StationOptions(), 1, 10_000, experiment.duration_s,
                                      signed=signed, log=lambda text: None)

    def close(self) -> None:
        for link in (self.station_link, self.vehicle, self.attacker):
            link.close()


@pytest.fixture(scope="module", params=[False, True], ids=["unsigned", "signed"])
def station_bench(request):
    made = StationBench(signed=request.param)
    yield made
    made.close()


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(batch=st.lists(VEHICLE_MESSAGES, min_size=1, max_size=8))
def test_no_packet_breaks_what_the_station_holds(station_bench, batch):
    """Whatever arrives, the station's receiving raises nothing and keeps only finite values:
    the parameters it checks, the pilot gain, and the states it would hand the controller."""
    station = station_bench.station
    for message in batch:
        assert station_bench.attacker.send(message)
        assert station_bench.vehicle.send(message)
    time.sleep(0.002)
    station._poll(0.01)
    assert all(math.isfinite(v) for v in station.params.values())
    assert station.pilot_gain is None or math.isfinite(station.pilot_gain)
    for value in (station.assembler.attitude, station.assembler.position):
        assert value is None or all(math.isfinite(v) for v in value[1:])
