"""The bridge's pieces without processes: framing equal to pymavlink's, the per-datagram
parser and its counters, signing that forgeries cannot lock out, endpoint URLs, message
validation, TCP, and tlogs."""

from __future__ import annotations

import math
import struct
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sqs_cosim.bridge import messages
from sqs_cosim.bridge.fastpath import Packer, decode_v2
from sqs_cosim.bridge.link import Link
from sqs_cosim.bridge.signing import Verifier, load_key, wall_timestamp
from sqs_cosim.bridge.tlog import TlogWriter
from sqs_cosim.bridge.transport import open_transport, parse_endpoint
from sqs_cosim.cosim.state_codec import encode_state
from sqs_cosim.errors import ConfigError

KEY = bytes(range(32))
STATE = encode_state(120_000, [1.5, -2.25, 3.0], [0.5, 0.5, -0.5, 0.5], [0.1, -0.2, 0.3, 0.01, -0.02, 0.03])


THETA = np.linspace(-1, 1, 18)


def all_messages():
    """(ours, pymavlink's): what the bridge sends, next to the same message built by the
    dialect's own constructor, field by field, for the profile's templated payloads."""
    nan_covariance = [math.nan] + [0.0] * 20
    p, q, v = STATE.values[0:3], list(STATE.values[3:7]), STATE.values[7:13]
    commands = [0.25, -1.0, 1.0, 0.0, 0.5, 0, 0, 0]
    theta32 = THETA.astype(np.float32).astype(float).tolist()
    templated = [
        (messages.odometry(STATE), mavlink2.MAVLink_odometry_message(
            120_000, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD, *p, q, *v, nan_covariance,
            nan_covariance, 0, mavlink2.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)),
        (messages.actuator_controls(120_000, commands, True), mavlink2.MAVLink_hil_actuator_controls_message(
            120_000, commands + [0.0] * 8, messages.ARMED_HIL_MODE, 1)),
        (messages.actuator_controls(7, [0.0] * 3, False), mavlink2.MAVLink_hil_actuator_controls_message(
            7, [0.0] * 16, messages.ARMED_HIL_MODE, 0)),
        (messages.diagnostics(120_000, 3, THETA), mavlink2.MAVLink_debug_float_array_message(
            120_000, b"sqs_ctrl", 0, [3.0] + theta32 + [0.0] * 39)),
        (messages.diagnostics(5, 0, [0.5, 0.0, 0.0]), mavlink2.MAVLink_debug_float_array_message(
            5, b"sqs_ctrl", 0, [0.0, 0.5] + [0.0] * 56)),  # trailing zeros stripped into the data
    ]
    plain = [messages.vehicle_heartbeat(), messages.controller_heartbeat(), messages.attitude_quaternion(120, STATE),
             messages.local_position_ned(120, STATE, np.array([0.1, 0.2, 0.3])),
             messages.command_ack(511, mavlink2.MAV_RESULT_UNSUPPORTED, 255, 190)]
    return templated + [(m, m) for m in plain]


@pytest.mark.parametrize("signed", [False, True])
def test_fast_framing_is_byte_for_byte_pymavlinks(signed):
    reference = mavlink2.MAVLink(None, 1, 1)
    from sqs_cosim.bridge.signing import Signer

    signer = Signer(KEY, 3) if signed else None
    ours = Packer(1, 1, signer)
    if signed:
        reference.signing.secret_key, reference.signing.link_id, reference.signing.sign_outgoing = KEY, 3, True
    for message, theirs_message in all_messages():
        if signed:
            reference.signing.timestamp = signer.timestamp + 1 if signer.timestamp + 1 > wall_timestamp() else 0
        theirs = theirs_message.pack(reference)
        reference.seq = (reference.seq + 1) % 256
        mine = ours.pack(message)
        if signed:  # same bytes up to the timestamp; the signature checks out either way
            assert mine[:-13] == theirs[:-13] and Verifier(KEY).signature_ok(mine)
        else:
            assert mine == theirs, theirs_message.get_type()
        decoded = mavlink2.MAVLink(None).decode(bytearray(mine))
        fast = decode_v2(mine, {theirs_message.get_msgId()})
        assert (fast.get_msgId(), fast.get_type()) == (decoded.get_msgId(), decoded.get_type())
        assert (fast.get_srcSystem(), fast.get_srcComponent(), fast.get_seq()) == (1, 1, decoded.get_seq())
        assert_same_fields(fast, decoded)


def assert_same_fields(fast, decoded):
    """Every field of a FastMessage equals pymavlink's (arrays as tuples rather than lists)."""
    for name in decoded.get_fieldnames():
        ours, theirs = getattr(fast, name), getattr(decoded, name)
        if isinstance(theirs, list):
            assert isinstance(ours, tuple), (decoded.get_type(), name)
            ours = list(ours)
        assert repr(ours) == repr(theirs), (decoded.get_type(), name)


_SAMPLE = {"uint8_t": 200, "int8_t": -100, "uint16_t": 60000, "int16_t": -30000, "uint32_t": 4_000_000_000,
           "int32_t": -2_000_000_000, "uint64_t": 2**63 + 5, "int64_t": -(2**62), "float": -1.25, "double": 3.5e300}


def sample_message(cls):
    """A message of any type with a value in every field (arrays end with a zero, so their
    trailing zeros are stripped on the wire and restored by the decoder)."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        n = lengths[name]
        if ftype == "char":
            args.append("sqs"[:max(1, n - 1)].encode())
        elif n:
            args.append([_SAMPLE[ftype]] * (n - 1) + [0])
        else:
            args.append(_SAMPLE[ftype])
    return cls(*args)


@pytest.mark.parametrize("signed", [False, True])
def test_fast_framing_and_decoding_equal_pymavlinks_for_every_message_of_the_dialect(signed):
    from sqs_cosim.bridge.signing import Signer

    packer = Packer(9, 42, Signer(KEY, 1) if signed else None)
    reference = mavlink2.MAVLink(None, 9, 42)
    for msgid, cls in mavlink2.mavlink_map.items():
        reference.seq = packer.seq
        frame = packer.pack(sample_message(cls))
        if not signed:
            assert frame == sample_message(cls).pack(reference), cls.msgname
        decoded = mavlink2.MAVLink(None).decode(bytearray(frame))
        fast = decode_v2(frame, {msgid})
        assert (fast.get_msgId(), fast.get_type(), fast.get_srcSystem(), fast.get_srcComponent()) == \
            (msgid, decoded.get_type(), 9, 42)
        assert_same_fields(fast, decoded)


def test_payloads_turn_into_the_dialects_messages_and_bad_crcs_are_refused():
    message = messages.actuator_controls(10_000, [0.5] * 8, True).message()
    assert isinstance(message, mavlink2.MAVLink_hil_actuator_controls_message)
    assert message.time_usec == 10_000 and message.controls == [0.5] * 8 + [0.0] * 8 and message.flags == 1
    frame = bytearray(Packer(1, 191).pack(messages.odometry(STATE)))
    frame[20] ^= 1
    assert decode_v2(bytes(frame), {messages.ODOMETRY}) is False
    assert decode_v2(bytes(frame), {messages.HEARTBEAT}) is None  # not a fast id: the dialect's business


def pair(signing_key=None, peer_key="same"):
    """A listening plant-like link and a sending controller-like link on loopback."""
    a = Link(open_transport("udp:127.0.0.1:0"), 1, 1, {(1, 191)}, signing_key=signing_key, link_id=1)
    port = a.transport.local_address[1]
    b_key = signing_key if peer_key == "same" else peer_key
    b = Link(open_transport(f"udpout:127.0.0.1:{port}"), 1, 191, {(1, 1)}, signing_key=b_key, link_id=2)
    return a, b


def receive_all(link, expected, timeout_s=2.0):
    """The messages received, each source followed, as an application that accepts them would."""
    got = []
    deadline = time.monotonic() + timeout_s
    while len(got) < expected and time.monotonic() < deadline:
        for message, source in link.receive(0.05):
            link.follow(source)
            got.append(message)
    return got


def test_a_truncated_datagram_does_not_swallow_the_next_and_everything_bad_is_counted():
    a, b = pair()
    try:
        good = b.pack(messages.actuator_controls(10_000, [0.1] * 8, True))
        flipped = bytearray(good)
        flipped[15] ^= 0x10
        wrong_ids = Packer(7, 7).pack(messages.actuator_controls(10_000, [0.1] * 8, True))
        unknown = bytearray(Packer(1, 191).pack(messages.vehicle_heartbeat()))
        unknown[7:10] = (9999).to_bytes(3, "little")  # no such message
        for datagram in (good[:20], good, b"\x00garbage\xfd\x01", bytes(flipped), bytes(5000), wrong_ids,
                         bytes(unknown), good + good[:-5], b"junk" + good):
            b.send_bytes(datagram)
        got = receive_all(a, 3, 2.0)
        assert [m.get_type() for m in got] == ["HIL_ACTUATOR_CONTROLS"] * 3  # the good ones, none lost
        c = a.counters
        assert c.datagrams == 9 and c.truncated >= 2 and c.bad_crc >= 1 and c.oversize_datagrams == 1
        assert c.wrong_ids == 1 and c.unknown_msgid == 1 and c.garbage_bytes >= 10 and c.packets == 3
    finally:
        a.close()
        b.close()


class _Held:
    """A plant standing still (what `VehicleLink.publish` reads)."""

    eta = np.zeros(6)
    quaternion = np.array([1.0, 0.0, 0.0, 0.0])
    nu = np.zeros(6)


def test_setpoints_that_arrive_with_the_answer_are_counted_too():
    """A replayed old setpoint and a second, different answer in the same receive as the
    genuine answer: the first answer is taken, the other two counted (not dropped unseen)."""
    from sqs_cosim.bridge.options import VehicleOptions
    from sqs_cosim.bridge.vehicle_link import LockstepControllerProxy, VehicleLink

    a, b = pair()
    vehicle = VehicleLink(a)
    proxy = LockstepControllerProxy(vehicle, retry_ms=1000.0, max_retries=VehicleOptions.max_retries)

    def answer(stamp, value):
        return b.pack(messages.diagnostics(stamp, 0, THETA)) + b.pack(messages.actuator_controls(
            stamp, [value] * 8, True))

    try:
        b.send_bytes(answer(0, 0.1))
        assert proxy.commands(0, 0, _Held()).tolist() == [np.float32(0.1)] * 8
        for datagram in (answer(10_000, 0.2), answer(0, 0.1), answer(10_000, 0.3)):
            b.send_bytes(datagram)
        time.sleep(0.05)  # all three in the socket: one receive
        assert proxy.commands(1, 10_000, _Held()).tolist() == [np.float32(0.2)] * 8
    finally:
        a.close()
        b.close()
    stats = vehicle.stats
    assert (stats["setpoints"], stats["stale_setpoints"], stats["conflicting_setpoints"]) == (2, 2, 1)
    assert stats["future_setpoints"] == 0


def test_refusals_are_logged_at_the_first_the_tenth_and_the_hundredth_of_a_kind():
    lines = []
    a = Link(open_transport("udp:127.0.0.1:0"), 1, 1, {(1, 191)}, log=lines.append)
    sender = Link(open_transport(f"udpout:127.0.0.1:{a.transport.local_address[1]}"), 7, 7, {(1, 1)})
    try:
        wrong_ids = sender.pack(messages.actuator_controls(10_000, [0.1] * 8, True))
        for _ in range(120):
            sender.send_bytes(wrong_ids)
        deadline = time.monotonic() + 5
        while a.counters.wrong_ids < 120 and time.monotonic() < deadline:
            a.receive(0.05)
    finally:
        a.close()
        sender.close()
    assert a.counters.wrong_ids == 120
    assert [line.rsplit(", ", 1)[1] for line in lines] == ["1 so far", "10 so far", "100 so far"]
    assert all(line.startswith("link udp:127.0.0.1:0: refused wrong_ids (from ('127.0.0.1', ") for line in lines)


def test_signed_link_refuses_unsigned_mavlink1_forged_and_replayed_and_is_not_locked_out():
    a, b = pair(KEY)
    try:
        msg = messages.actuator_controls(10_000, [0.1] * 8, True)
        b.send(msg)
        assert len(receive_all(a, 1)) == 1
        forger = mavlink2.MAVLink(None, 1, 191)
        forger.signing.secret_key, forger.signing.sign_outgoing = bytes(32), True
        forger.signing.link_id, forger.signing.timestamp = 2, 2**47  # wrong key, far-future stamp
        replay = b.pack(msg)
        b.send_bytes(replay)
        dialect_msg = msg.message()  # for pymavlink's own packer
        for datagram in (dialect_msg.pack(forger), Packer(1, 191).pack(msg),
                         dialect_msg.pack(mavlink2.MAVLink(None, 1, 191), force_mavlink1=True), replay):
            b.send_bytes(datagram)
        b.send(msg)  # genuine, after the forgery: still accepted
        got = receive_all(a, 2)
        assert len(got) == 2
        c = a.counters
        assert (c.bad_signature, c.unsigned_refused, c.mavlink1_refused, c.replayed) == (1, 1, 1, 1)
    finally:
        a.close()
        b.close()


def test_signing_timestamps_follow_the_wall_clock_and_only_grow():
    from sqs_cosim.bridge.signing import Signer

    signer = Signer(KEY, 1)
    stamps = [signer.next_timestamp() for _ in range(1000)]
    assert all(later > earlier for earlier, later in zip(stamps, stamps[1:]))
    assert abs(stamps[0] - (time.time() - 1420070400) * 1e5) < 1e5  # within 1 s of "now since 2015"


def test_keys_endpoints_and_setpoint_validation(tmp_path):
    (tmp_path / "raw").write_bytes(KEY)
    (tmp_path / "hex").write_text(KEY.hex() + "\n")
    (tmp_path / "short").write_bytes(b"x" * 31)
    assert load_key(tmp_path / "raw") == KEY == load_key(tmp_path / "hex")
    with pytest.raises(ConfigError, match="exactly 32 bytes"):
        load_key(tmp_path / "short")
    assert parse_endpoint("udpin:127.0.0.1:14560").scheme == "udp"
    assert parse_endpoint("tcpin:127.0.0.1:0").port == 0
    for bad in ("udp:127.0.0.1", "serial:/dev/ttyS0:57600", "udpout:127.0.0.1:0", "udp:127.0.0.1:x"):
        with pytest.raises(ConfigError, match="bad MAVLink endpoint"):
            parse_endpoint(bad)
    decoded = decode_v2(Packer(1, 191).pack(messages.actuator_controls(0, [2.0, -3.0, 0.5] + [0] * 5, True)),
                        {messages.HIL_ACTUATOR_CONTROLS})
    commands, clamped = messages.commands_from_actuator_controls(decoded, 8)
    assert clamped and commands.tolist() == [1.0, -1.0, 0.5, 0, 0, 0, 0, 0]
    for bad in (math.inf, -math.inf, math.nan):  # decoded fields are read-only: send the bad value
        decoded = decode_v2(Packer(1, 191).pack(messages.actuator_controls(0, [0.5, 0, 0, bad, 0, 0, 0, 0], True)),
                            {messages.HIL_ACTUATOR_CONTROLS})
        assert messages.commands_from_actuator_controls(decoded, 8) == (None, False)


def test_tcp_endpoints_carry_the_stream():
    server = Link(open_transport("tcpin:127.0.0.1:0"), 1, 1, {(1, 191)})
    client = Link(open_transport(f"tcp:127.0.0.1:{server.transport.local_address[1]}"), 1, 191, {(1, 1)})
    try:
        for k in range(50):
            client.send(messages.actuator_controls(k, [0.1] * 8, True))
        got = receive_all(server, 50)
        assert [m.time_usec for m in got] == list(range(50))
        server.send(messages.odometry(STATE))
        assert receive_all(client, 1)[0].x == 1.5
    finally:
        client.close()
        server.close()


def test_tlog_records_sent_and_received_packets_for_mavlogdump(tmp_path):
    from pymavlink import mavutil

    a, b = pair()
    b.tlog = TlogWriter(tmp_path / "c.tlog")
    try:
        b.send(messages.controller_heartbeat())
        b.send(messages.actuator_controls(10_000, [0.1] * 8, True))
        receive_all(a, 2)
        a.send(messages.odometry(STATE))
        receive_all(b, 1)
    finally:
        a.close()
        b.close()
    data = (tmp_path / "c.tlog").read_bytes()
    assert struct.unpack(">Q", data[:8])[0] == pytest.approx(time.time() * 1e6, abs=60e6)
    log = mavutil.mavlink_connection(str(tmp_path / "c.tlog"), dialect="common")
    kinds = []
    while (m := log.recv_match()) is not None:
        kinds.append(m.get_type())
    assert kinds == ["HEARTBEAT", "HIL_ACTUATOR_CONTROLS", "ODOMETRY"]


def test_udp_receive_waits_up_to_the_timeout_then_returns_everything_pending():
    listener = open_transport("udp:127.0.0.1:0")
    port = listener.local_address[1]
    sender = open_transport(f"udpout:127.0.0.1:{port}")
    try:
        start = time.monotonic()
        assert listener.receive(0.0) == [] and time.monotonic() - start < 0.02
        assert listener.receive(0.05) == [] and time.monotonic() - start >= 0.05
        for k in range(3):
            sender.send(bytes([k]) * 10)
        time.sleep(0.05)
        got = listener.receive(1.0)
        assert [data for data, _ in got] == [bytes([k]) * 10 for k in range(3)]
        assert got[0][1] == sender.local_address
        late = threading.Timer(0.05, sender.send, (b"late",))
        start = time.monotonic()
        late.start()
        assert [data for data, _ in listener.receive(2.0)] == [b"late"]
        assert time.monotonic() - start < 1.0  # woken by the datagram, not by the timeout
        late.join()
    finally:
        listener.close()
        sender.close()


def test_a_send_before_the_peer_is_known_is_no_drop_but_counted_apart():
    """docs/results.md: a clean loopback run's listening side sends its heartbeats (one a
    second) while it waits for the controller: those went nowhere, and are send_no_peer, not
    send_dropped (which said 3 on a clean run)."""
    from sqs_cosim.bridge import messages

    listener = Link(open_transport("udp:127.0.0.1:0"), 1, 1, {(1, 191)})
    sender = Link(open_transport(f"udpout:127.0.0.1:{listener.transport.local_address[1]}"), 1, 191, {(1, 1)})
    try:
        for _ in range(3):
            assert listener.send(messages.controller_heartbeat()) is False  # nobody to send to yet
        sender.send(messages.controller_heartbeat())
        [(_, source)] = listener.receive(1.0)
        assert listener.follow(source)  # the peer is known from its first packet on
        assert listener.send(messages.controller_heartbeat()) is True
        counters = listener.counters_dict()
        assert (counters["send_no_peer"], counters["send_dropped"], counters["packets_sent"]) == (3, 0, 4)
        assert sender.counters_dict()["send_no_peer"] == 0  # udpout: its peer is fixed
    finally:
        listener.close()
        sender.close()
