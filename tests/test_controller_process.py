"""The controller process's one skeleton (`run_controller`) with a stand-in profile: the report
is written however the run ends, a signal becomes the reason, an error is raised after the
report, the signal handlers come back; and the protocol rules both profiles share: the end of
a run and the [ardusub] check."""

from __future__ import annotations

import dataclasses
import json
import os
import signal

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sqs_cosim.bridge import messages
from sqs_cosim.bridge.ardusub.table import require_ardusub_table
from sqs_cosim.bridge.controller_process import run_controller
from sqs_cosim.bridge.end_of_run import HEARTBEATS_SENT, EndOfRun, send_end_of_run
from sqs_cosim.bridge.options import LinkOptions
from sqs_cosim.errors import ConfigError
from sqs_cosim.experiment import load_experiment
from sqs_cosim.run_setup import make_design

EXPERIMENT = load_experiment().with_changes(duration_s=2.0)


@pytest.fixture(scope="module")
def design():
    return make_design(EXPERIMENT)


class StandIn:
    """A profile that records what the skeleton asks of it; `serve` runs `action`."""

    heartbeat = staticmethod(messages.controller_heartbeat)
    profile = "generic"

    def __init__(self, action):
        self.action = action
        self.calls: list[str] = []
        self.reason = ""

    def check(self, experiment):
        self.calls.append("check")

    def start(self, experiment, link_options, link, controller, period_us, should_stop, own):
        self.calls.append("start")
        self.period_us, self.should_stop, self.signed = period_us, should_stop, link.signed

    def serve(self):
        self.calls.append("serve")
        self.action(self)

    def stopped(self, why):
        self.reason = why

    def finish(self):
        self.calls.append("finish")
        return {"reason": self.reason, "steps": 0}


def _options():
    return LinkOptions(url="udp:127.0.0.1:0", system_id=1, component_id=191, peer_system_id=1, peer_component_id=1,
                       signing_key_file=None, link_id=2)


def test_a_signal_stops_the_run_and_becomes_its_reason(tmp_path, design):
    def serve(profile):
        os.kill(os.getpid(), signal.SIGTERM)  # noted by the skeleton's handler, not fatal
        assert profile.should_stop()
        profile.reason = "served"

    before = signal.getsignal(signal.SIGTERM)
    profile = StandIn(serve)
    report = run_controller(EXPERIMENT, _options(), profile, design=design, report=str(tmp_path / "c.json"),
                            port_file=str(tmp_path / "port"))
    assert profile.calls == ["check", "start", "serve", "finish"]
    assert report == {"reason": "terminated (SIGTERM)", "steps": 0}
    assert json.loads((tmp_path / "c.json").read_text()) == report
    assert (tmp_path / "port").read_text().startswith("127.0.0.1:")
    assert profile.period_us == 10_000 and profile.signed is False
    assert signal.getsignal(signal.SIGTERM) is before


def test_an_error_is_raised_after_the_report_is_written(tmp_path, design):
    def serve(profile):
        profile.reason = "the vehicle went away"
        raise OSError("the link failed")

    before = signal.getsignal(signal.SIGINT)
    profile = StandIn(serve)
    with pytest.raises(OSError, match="the link failed"):
        run_controller(EXPERIMENT, _options(), profile, design=design, report=str(tmp_path / "c.json"))
    assert json.loads((tmp_path / "c.json").read_text())["reason"] == "the vehicle went away"
    assert profile.calls[-1] == "finish" and signal.getsignal(signal.SIGINT) is before


def test_a_vehicle_without_an_ardusub_table_is_refused_before_anything_opens(design):
    from sqs_cosim.bridge.ardusub.station import ArduSubProfile
    from sqs_cosim.bridge.options import StationOptions

    bare = dataclasses.replace(EXPERIMENT.vehicle(), ardusub=None)
    with pytest.raises(ConfigError, match=r"^the experiment's vehicle file has no \[ardusub\] table: ArduSub's motor "
                                          r"numbering on it is unknown \(docs/ardusub\.md\)$"):
        require_ardusub_table(bare)
    assert require_ardusub_table(EXPERIMENT.vehicle()) is EXPERIMENT.vehicle().ardusub

    class Bare:
        def vehicle(self):
            return bare

    with pytest.raises(ConfigError, match="no \\[ardusub\\] table"):
        ArduSubProfile(StationOptions()).check(Bare())


class _Sent:
    def __init__(self):
        self.sent = []

    def send(self, *messages_):
        self.sent.append(messages_)
        return True


def test_the_end_of_a_run_is_three_poweroff_heartbeats_heard_once_signed_twice_unsigned():
    link = _Sent()
    send_end_of_run(link, messages.vehicle_heartbeat)
    assert HEARTBEATS_SENT == 3 and len(link.sent) == 3
    assert all(len(d) == 1 and d[0].system_status == mavlink2.MAV_STATE_POWEROFF for d in link.sent)
    assert link.sent[0][0].type == mavlink2.MAV_TYPE_SUBMARINE
    active = messages.vehicle_heartbeat()
    poweroff = link.sent[0][0]
    signed, unsigned = EndOfRun(signed=True), EndOfRun(signed=False)
    assert not signed.hear(active) and signed.hear(poweroff)
    assert not unsigned.hear(active) and not unsigned.hear(poweroff) and unsigned.hear(poweroff)
