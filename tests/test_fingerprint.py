"""The two MAVLink sides agree on what they share, or refuse at connect in one line that names
the first difference (`bridge/fingerprint.py`): the fingerprint's fields and wire form, an
ArduSub station against an emulated vehicle that answers and a real one that never does, and
real processes on loopback started by hand with different experiments, vehicles, designs and
profiles, in both start orders."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import time
from pathlib import Path

import pytest
from mavlink_tools import PYTHON, assert_same_trajectory, wait_for_file

from sqs_cosim.bridge import fingerprint as fp
from sqs_cosim.bridge.fastpath import Packer
from sqs_cosim.bridge.link import Link
from sqs_cosim.bridge.transport import open_transport
from sqs_cosim.controller.offline_design import Design
from sqs_cosim.errors import MismatchError
from sqs_cosim.experiment import default_experiment_path, load_experiment
from sqs_cosim.run_setup import make_design
from sqs_cosim.vehicle.vehicle_file import vehicle_file

DURATION = "2"
EXPERIMENT = load_experiment().with_changes(duration_s=float(DURATION))


@pytest.fixture(scope="module")
def design():
    return make_design(EXPERIMENT)


@pytest.fixture(scope="module")
def files(tmp_path_factory, design):
    """Experiment files that differ from the default in one thing each, and a design file
    that passes the experiment's check but is not the one it makes."""
    folder = tmp_path_factory.mktemp("fingerprint")
    text = default_experiment_path().read_text()
    assert 'layout = "heavy8"' in text and 'vehicle = "bluerov2_heavy"' in text
    (folder / "six.toml").write_text(text.replace('layout = "heavy8"', 'layout = "six"'))
    vehicle = folder / "heavier.toml"
    original = vehicle_file("bluerov2_heavy", "vehicle", "test").read_text()
    assert "mass_kg = 11.5" in original
    vehicle.write_text(original.replace("mass_kg = 11.5", "mass_kg = 11.6"))
    (folder / "heavier_vehicle.toml").write_text(text.replace('vehicle = "bluerov2_heavy"', f'vehicle = "{vehicle}"'))
    dataclasses.replace(design, gamma=design.gamma * 1.01).save(folder / "other_design.npz")
    return folder


# -- the fingerprint ---------------------------------------------------------------------

def test_equal_inputs_agree_and_each_field_tells_its_own_difference(files, design):
    own = fp.fingerprint(EXPERIMENT, design, "generic")
    saved = files / "same_design.npz"
    design.save(saved)
    assert own == fp.fingerprint(load_experiment().with_changes(duration_s=2.0), Design.load(saved), "generic")
    assert own.first_difference(fp.fingerprint(EXPERIMENT, design, "ardusub")) == "profile"
    six = load_experiment(files / "six.toml").with_changes(duration_s=2.0)
    assert own.first_difference(fp.fingerprint(six, design, "generic")) == "layout"
    heavier = load_experiment(files / "heavier_vehicle.toml").with_changes(duration_s=2.0)
    assert own.first_difference(fp.fingerprint(heavier, design, "generic")) == "vehicle"
    longer = EXPERIMENT.with_changes(duration_s=3.0)  # its design differs too: the cause is named
    assert own.first_difference(fp.fingerprint(longer, make_design(longer), "generic")) == "experiment"
    other = Design.load(files / "other_design.npz")
    assert own.first_difference(fp.fingerprint(EXPERIMENT, other, "generic")) == "design"
    # Where the file is, and how a number is written, are no part of it.
    moved = EXPERIMENT.with_changes(origin="/elsewhere/helix.toml")
    assert fp.fingerprint(moved, design, "generic") == own
    assert fp.digest({"r": 5}) == fp.digest({"r": 5.0}) != fp.digest({"r": 5.5})


def test_the_tunnel_carries_the_fingerprint_and_a_mismatch_is_one_line(files, design):
    own = fp.fingerprint(EXPERIMENT, design, "generic")
    six = fp.fingerprint(load_experiment(files / "six.toml").with_changes(duration_s=2.0), design, "generic")
    message = fp.tunnel(six, fp.OFFER, (1, 1))
    wire = Link(open_transport("udpout:127.0.0.1:9"), 0, 0, None)._decode(bytearray(Packer(1, 191).pack(message)))
    wire_view = fp.received(wire)
    assert wire_view == fp.Received(fp.OFFER, fp.FORMAT, six)
    assert fp.mismatch("plant", own, "controller", wire_view) == (
        "the controller's experiment differs from the plant's (layout: six vs heavy8): start both with the same "
        "experiment file")
    assert fp.mismatch("plant", own, "controller", fp.Received(fp.ANSWER, fp.FORMAT, own)) is None
    later = fp.Received(fp.OFFER, 2, None)
    assert fp.mismatch("plant", own, "controller", later) == (
        "the controller sends a fingerprint of format 2, this plant reads format 1: run the same sqs-cosim version "
        "on both sides")
    ardusub = fp.fingerprint(EXPERIMENT, design, "ardusub")
    assert fp.mismatch("plant", own, "controller", fp.Received(fp.OFFER, fp.FORMAT, ardusub)) == (
        "the controller speaks the ArduSub profile, this plant the generic one: add --autopilot ardusub to the "
        "plant, or remove it from the controller")
    message.payload_type = fp.PAYLOAD_TYPE + 1
    assert fp.received(message) is None  # someone else's tunnel


def test_an_offer_is_answered_and_after_the_connect_never_acted_on(files, design):
    class Sent:
        transport = type("T", (), {"peer": ("127.0.0.1", 1)})()

        def __init__(self):
            self.sent = []

        def send(self, *messages_):
            self.sent += messages_

    own = fp.fingerprint(EXPERIMENT, design, "ardusub")
    six = fp.fingerprint(load_experiment(files / "six.toml").with_changes(duration_s=2.0), design, "ardusub")
    offer = fp.tunnel(six, fp.OFFER, (1, 1))
    offer.get_srcSystem, offer.get_srcComponent = (lambda: 255), (lambda: 190)
    link = Sent()
    exchange = fp.Exchange(link, own, "plant", "controller", None)
    exchange.offer_due()
    assert link.sent == []  # a vehicle that hears everyone never offers
    with pytest.raises(MismatchError, match=r"^the controller's experiment differs from the plant's \(layout: six"):
        exchange.hear(offer)
    answer = link.sent[-1]
    assert (answer.target_system, answer.target_component) == (255, 190)
    assert fp.received(answer) == fp.Received(fp.ANSWER, fp.FORMAT, own)
    exchange.deciding = False  # armed: a station that offered nothing drives, and a late fingerprint moves nothing
    assert exchange.hear(offer) is True and len(link.sent) == 2 and exchange.peer is None


def test_a_station_compares_with_an_emulated_vehicle_and_drives_a_real_one_that_never_answers(design):
    from test_ardusub_station import _pair

    own = fp.fingerprint(EXPERIMENT, design, "ardusub")
    six = fp.fingerprint(EXPERIMENT.with_changes(controller={"layout": "six"}), design, "ardusub")
    for vehicle_has, expected in ((None, "not answered"), (own, "agreed"), (six, MismatchError)):
        station, autopilot, link = _pair()
        link.transport.peer = ("vehicle", 1)
        station.exchange = fp.Exchange(link, own, "controller", "plant", (1, 1))
        vehicle_refused = []
        if vehicle_has is not None:  # the emulated ArduSub; a real one counts the TUNNEL among other messages
            exchange = fp.Exchange(link.vehicle_link, vehicle_has, "plant", "controller", None)

            def hear(message, exchange=exchange, refused=vehicle_refused):
                try:
                    return exchange.hear(message)
                except MismatchError as exc:  # in its own process it would end; here the station goes on
                    refused.append(str(exc))
                    return True

            autopilot.on_fingerprint = hear
        if expected is MismatchError:
            with pytest.raises(MismatchError, match=r"^the plant's experiment differs from the controller's "
                                                    r"\(layout: six vs heavy8\): start both with the same "):
                station.setup()
            assert vehicle_refused == ["the controller's experiment differs from the plant's (layout: heavy8 vs six): "
                                       "start both with the same experiment file"]
            continue
        station.setup()
        station.arm()
        assert station.fingerprint == expected and autopilot.armed
        assert autopilot.counters.fingerprints == (expected == "agreed")


# -- real processes ----------------------------------------------------------------------

def _side(procs, tmp_path: Path, name: str, argv: list[str]):
    log = tmp_path / f"{name}.log"
    return procs.start(PYTHON + argv, log), log


def _plant_argv(tmp_path: Path, url: str, *extra: str) -> list[str]:
    return ["plant", "--link", url, "--port-file", str(tmp_path / "plant.port"), "--out", str(tmp_path / "plant"),
            "--no-plots", "--connect-timeout-s", "30", "--duration", DURATION, *extra]


def _controller_argv(tmp_path: Path, url: str, *extra: str) -> list[str]:
    return ["controller", "--link", url, "--port-file", str(tmp_path / "controller.port"), "--duration", DURATION,
            "--report", str(tmp_path / "controller.json"), *extra]


def _ended(process, log: Path, timeout_s: float = 60) -> tuple[int, list[str]]:
    code = process.wait(timeout_s)
    return code, [line for line in log.read_text().splitlines() if line.startswith("sqs-cosim: error:")]


def _refused_both_ways(tmp_path, procs, plant_extra=(), controller_extra=(), plant_listens=True):
    """Start the listening side, then the other against its port; (plant's error lines, the
    plant's summary, the controller's error lines, seconds from the second side's link being
    open to both ends)."""
    if plant_listens:
        plant, plant_log = _side(procs, tmp_path, "plant", _plant_argv(tmp_path, "udp:127.0.0.1:0", *plant_extra))
        port = wait_for_file(tmp_path / "plant.port", 60, plant).rsplit(":", 1)[1]
        controller, controller_log = _side(procs, tmp_path, "controller", _controller_argv(
            tmp_path, f"udpout:127.0.0.1:{port}", *controller_extra))
        wait_for_file(tmp_path / "controller.port", 60, controller)
    else:
        controller, controller_log = _side(procs, tmp_path, "controller", _controller_argv(
            tmp_path, "udp:127.0.0.1:0", *controller_extra))
        port = wait_for_file(tmp_path / "controller.port", 60, controller).rsplit(":", 1)[1]
        plant, plant_log = _side(procs, tmp_path, "plant", _plant_argv(tmp_path, f"udpout:127.0.0.1:{port}",
                                                                       *plant_extra))
        wait_for_file(tmp_path / "plant.port", 60, plant)
    opened = time.monotonic()
    plant_code, plant_errors = _ended(plant, plant_log)
    controller_code, controller_errors = _ended(controller, controller_log)
    took = time.monotonic() - opened
    assert plant_code == 1 and controller_code == 2, (plant_log.read_text(), controller_log.read_text())
    summary = json.loads((tmp_path / "plant" / "summary.json").read_text())
    assert summary["complete"] is False and summary["steps"] == 0
    assert (tmp_path / "plant" / "design.npz").exists()  # what was computed stays
    assert json.loads((tmp_path / "controller.json").read_text())["reason"] == controller_errors[0][18:]
    return plant_errors, summary, controller_errors, took


def _plant_refusal(reason: str, tmp_path: Path) -> list[str]:
    return [f"sqs-cosim: error: run incomplete: {reason}; the steps up to then are in {tmp_path / 'plant' / 'result.csv'}"]


@pytest.mark.processes
@pytest.mark.parametrize("case", ["layout", "vehicle", "design"])
def test_sides_started_with_different_experiments_vehicles_or_designs_are_refused(tmp_path, procs, files, design,
                                                                                   case):
    given = {"layout": ["--config", str(files / "six.toml")],
             "vehicle": ["--config", str(files / "heavier_vehicle.toml")],
             "design": ["--design", str(files / "other_design.npz")]}[case]
    plant_errors, summary, controller_errors, _ = _refused_both_ways(tmp_path, procs, controller_extra=given)
    plant_has = fp.fingerprint(EXPERIMENT, None, "generic")  # no --design: made from the experiment
    controller_experiment = load_experiment(given[1]).with_changes(duration_s=2.0) if case != "design" else EXPERIMENT
    controller_design = Design.load(given[1]) if case == "design" else None
    controller_has = fp.fingerprint(controller_experiment, controller_design, "generic")
    what, fix = {"layout": ("experiment", "start both with the same experiment file"),
                 "vehicle": ("vehicle", "give both the same vehicle file (the experiment's 'vehicle')"),
                 "design": ("design", "give both the same --design file, or neither")}[case]
    shown = (plant_has.shown(case), controller_has.shown(case))
    if case == "layout":
        assert shown == ("heavy8", "six")
    assert controller_errors == [f"sqs-cosim: error: the plant's {what} differs from the controller's "
                                 f"({case}: {shown[0]} vs {shown[1]}): {fix}"]
    reason = f"the controller's {what} differs from the plant's ({case}: {shown[1]} vs {shown[0]}): {fix}"
    assert summary["reason"] == reason and plant_errors == _plant_refusal(reason, tmp_path)


@pytest.mark.processes
@pytest.mark.parametrize("anchored", [False, True])
def test_sides_started_by_hand_from_one_experiment_agree_and_run_as_in_process(tmp_path, procs, anchored):
    """Each side designs from the experiment (no --design): the designs are not compared, the
    experiment is; with anchor = "vehicle" the plant resolves it before it connects and the
    controller at its first state, and the two still agree (the trajectory as written). A pair
    started so was refused "design differs" before."""
    import sys

    config = tmp_path / "same.toml"
    text = default_experiment_path().read_text()
    config.write_text(text.replace("[trajectory]", '[trajectory]\nanchor = "vehicle"', 1) if anchored else text)
    assert load_experiment(config).anchor_pending == anchored
    plant, plant_log = _side(procs, tmp_path, "plant", _plant_argv(tmp_path, "udp:127.0.0.1:0", "--config",
                                                                   str(config)))
    port = wait_for_file(tmp_path / "plant.port", 60, plant).rsplit(":", 1)[1]
    controller, controller_log = _side(procs, tmp_path, "controller", _controller_argv(
        tmp_path, f"udpout:127.0.0.1:{port}", "--config", str(config)))
    assert _ended(plant, plant_log) == (0, []), plant_log.read_text()
    assert _ended(controller, controller_log) == (0, []), controller_log.read_text()
    in_process = tmp_path / "in_process"
    subprocess.run([sys.executable, "-m", "sqs_cosim", "run", "--in-process", "--config", str(config), "--duration",
                    DURATION, "--no-plots", "--out", str(in_process)], check=True, capture_output=True, timeout=120)
    assert_same_trajectory(in_process / "result.csv", tmp_path / "plant" / "result.csv")


PROFILE_LINES = {
    ("plant", "generic"): "the controller speaks the ArduSub profile, this plant the generic one: add --autopilot "
                          "ardusub to the plant, or remove it from the controller",
    ("controller", "ardusub"): "the plant speaks the generic profile, this controller the ArduSub one: remove "
                               "--autopilot ardusub from the controller, or add it to the plant",
    ("plant", "ardusub"): "the controller speaks the generic profile, this plant the ArduSub one: remove --autopilot "
                          "ardusub from the plant, or add it to the controller",
    ("controller", "generic"): "the plant speaks the ArduSub profile, this controller the generic one: add "
                               "--autopilot ardusub to the controller, or remove it from the plant",
}


@pytest.mark.processes
@pytest.mark.parametrize("ardusub_side", ["controller", "plant"])
@pytest.mark.parametrize("listener", ["plant", "controller"])
def test_a_profile_mismatch_is_named_at_once_whichever_side_listens(tmp_path, procs, ardusub_side, listener):
    ardusub = ["--autopilot", "ardusub"]
    plant_errors, summary, controller_errors, took = _refused_both_ways(
        tmp_path, procs, plant_extra=ardusub if ardusub_side == "plant" else (),
        controller_extra=ardusub if ardusub_side == "controller" else (), plant_listens=listener == "plant")
    plant_profile = "ardusub" if ardusub_side == "plant" else "generic"
    controller_profile = "generic" if ardusub_side == "plant" else "ardusub"
    assert controller_errors == [f"sqs-cosim: error: {PROFILE_LINES['controller', controller_profile]}"]
    reason = PROFILE_LINES["plant", plant_profile]
    assert summary["reason"] == reason and plant_errors == _plant_refusal(reason, tmp_path)
    assert took < 5.0  # within a second or so of the second side's link opening; the timeouts were 25-30 s


@pytest.mark.processes
def test_the_launcher_passes_the_check_and_an_ardusub_station_drives_the_sitl_emulation_unanswered(tmp_path):
    for name, extra in (("generic", ()), ("ardusub", ("--autopilot", "ardusub"))):
        out = tmp_path / name
        result = subprocess.run(PYTHON + ["run", "--duration", "1", "--no-plots", "--out", str(out), *extra],
                                capture_output=True, text=True, timeout=180)
        assert result.returncode == 0, result.stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["complete"] is True
        if name == "generic":
            assert summary["link"]["fingerprints"] >= 1 and summary["link"]["controller"]["fingerprints"] >= 1
            assert summary["link"]["controller"]["early_states"] == 0
        else:  # the run's ArduSub is the SITL emulation, which knows no experiment: a real ArduSub's answer
            assert summary["link"]["controller"]["fingerprint"] == "not answered"
            assert summary["ardusub"]["vehicle"]["fingerprints"] == 0



def test_a_link_keeps_what_strangers_say_while_asked_and_refuses_it_all_the_same(design):
    """How the generic plant hears an ArduSub station (ids 255,190): only while connecting, and
    on a signed link only what is signed with the key."""
    import socket

    from sqs_cosim.bridge import messages
    from sqs_cosim.bridge.signing import Signer

    key = bytes(range(32))
    station_fp = fp.fingerprint(EXPERIMENT, design, "ardusub")
    said = [messages.heartbeat(6, 8), fp.tunnel(station_fp, fp.OFFER, (1, 1))]
    for signed in (False, True):
        link = Link(open_transport("udp:127.0.0.1:0"), 1, 1, {(1, 191)}, signing_key=key if signed else None)
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            address = link.transport.local_address
            forger = Packer(255, 190, Signer(bytes(32), 0) if signed else None)
            station = Packer(255, 190, Signer(key, 0) if signed else None)
            sender.sendto(b"".join(station.pack(m) for m in said), address)
            assert link.receive(0.5) == [] and link.strangers is None  # not asked: only refused
            link.strangers = []
            for packer in (forger, station) if signed else (station,):
                sender.sendto(b"".join(packer.pack(m) for m in said), address)
            deadline = time.monotonic() + 2
            while len(link.strangers) < 2 and time.monotonic() < deadline:
                assert link.receive(0.1) == []
            heard = [m.get_msgId() for m, _ in link.strangers]
            assert heard == [0, fp.TUNNEL] and fp.received(link.strangers[1][0]).fingerprint == station_fp
            assert link.counters.wrong_ids == (6 if signed else 4) and link.counters.packets == 0
        finally:
            sender.close()
            link.close()


@pytest.mark.processes
def test_a_controller_that_sends_no_fingerprint_is_refused_after_3_s(tmp_path, procs):
    import socket

    from sqs_cosim.bridge import messages

    plant, log = _side(procs, tmp_path, "plant", _plant_argv(tmp_path, "udp:127.0.0.1:0"))
    port = int(wait_for_file(tmp_path / "plant.port", 60, plant).rsplit(":", 1)[1])
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # a controller of another program: HEARTBEAT only
    packer = Packer(1, 191)
    try:
        deadline = time.monotonic() + 20
        while plant.poll() is None and time.monotonic() < deadline:
            other.sendto(packer.pack(messages.controller_heartbeat()), ("127.0.0.1", port))
            time.sleep(0.2)
    finally:
        other.close()
    code, errors = _ended(plant, log)
    reason = ("the controller sends HEARTBEAT but no fingerprint within 3 s: it is not an sqs-cosim controller of "
              "this version; start it with this sqs-cosim (docs/mavlink-hil.md#what-the-two-sides-must-agree-on)")
    assert code == 1 and errors == _plant_refusal(reason, tmp_path)
