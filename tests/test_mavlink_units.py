"""The bridge's pieces without processes: framing equal to pymavlink's, the per-datagram
parser and its counters, signing that forgeries cannot lock out, endpoint URLs, message
validation, TCP, and tlogs."""

from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from bridge import messages
from bridge.fastpath import Packer, decode_v2
from bridge.link import Link
from bridge.signing import Verifier, load_key, wall_timestamp
from bridge.state_codec import encode_state
from bridge.tlog import TlogWriter
from bridge.transport import open_transport, parse_endpoint
from sqs_cosim.errors import ConfigError

KEY = bytes(range(32))
STATE = encode_state(120_000, [1.5, -2.25, 3.0], [0.5, 0.5, -0.5, 0.5], [0.1, -0.2, 0.3, 0.01, -0.02, 0.03])


def all_messages():
    return [messages.odometry(STATE), messages.actuator_controls(120_000, [0.25, -1.0, 1.0, 0.0, 0.5, 0, 0, 0], True),
            messages.diagnostics(120_000, 3, np.linspace(-1, 1, 18)), messages.vehicle_heartbeat(),
            messages.controller_heartbeat(), messages.attitude_quaternion(120, STATE),
            messages.local_position_ned(120, STATE, np.array([0.1, 0.2, 0.3])),
            messages.command_ack(511, mavlink2.MAV_RESULT_UNSUPPORTED, 255, 190)]


@pytest.mark.parametrize("signed", [False, True])
def test_fast_framing_is_byte_for_byte_pymavlinks(signed):
    reference = mavlink2.MAVLink(None, 1, 1)
    from bridge.signing import Signer

    signer = Signer(KEY, 3) if signed else None
    ours = Packer(1, 1, signer)
    if signed:
        reference.signing.secret_key, reference.signing.link_id, reference.signing.sign_outgoing = KEY, 3, True
    for message in all_messages():
        if signed:
            reference.signing.timestamp = signer.timestamp + 1 if signer.timestamp + 1 > wall_timestamp() else 0
        theirs = message.pack(reference)
        reference.seq = (reference.seq + 1) % 256
        mine = ours.pack(message)
        if signed:  # same bytes up to the timestamp; the signature checks out either way
            assert mine[:-13] == theirs[:-13] and Verifier(KEY).signature_ok(mine)
        else:
            assert mine == theirs, message.get_type()
        decoded = mavlink2.MAVLink(None).decode(bytearray(mine))
        fast = decode_v2(mine, {message.id})
        for name in decoded.get_fieldnames():
            assert repr(getattr(fast, name)) == repr(getattr(decoded, name)), (message.get_type(), name)


def pair(signing_key=None, peer_key="same"):
    """A listening plant-like link and a sending controller-like link on loopback."""
    a = Link(open_transport("udp:127.0.0.1:0"), 1, 1, {(1, 191)}, signing_key=signing_key, link_id=1)
    port = a.transport.local_address[1]
    b_key = signing_key if peer_key == "same" else peer_key
    b = Link(open_transport(f"udpout:127.0.0.1:{port}"), 1, 191, {(1, 1)}, signing_key=b_key, link_id=2)
    return a, b


def receive_all(link, expected, timeout_s=2.0):
    got = []
    deadline = time.monotonic() + timeout_s
    while len(got) < expected and time.monotonic() < deadline:
        got += link.receive(0.05)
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
        for datagram in (msg.pack(forger), Packer(1, 191).pack(msg), msg.pack(mavlink2.MAVLink(None, 1, 191), force_mavlink1=True),
                         replay):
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
    from bridge.signing import Signer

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
    decoded.controls[3] = math.inf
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
