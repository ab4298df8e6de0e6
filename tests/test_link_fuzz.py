"""Property-based fuzz of the link's parser and policy (hypothesis): 10^5 random and mutated
datagrams per case, sent over real loopback sockets from an attacker's address to both ends
of a connected link. Invariants: nothing raises; no refused frame moves a peer; on a signed
link nothing the attacker sends is accepted and the streams' stamps stay as they were; on an
unsigned one every setpoint handed on is finite and within [-1, 1], and the controller's
stamp advances by at most what the protocol allows."""

from __future__ import annotations

import math
import os
import random
import socket

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sqs_cosim.bridge import messages
from sqs_cosim.bridge.controller_link import ControllerLink
from sqs_cosim.bridge.fastpath import Packer
from sqs_cosim.bridge.link import Link
from sqs_cosim.bridge.transport import open_transport
from sqs_cosim.bridge.vehicle_link import VehicleLink
from sqs_cosim.cosim.state_codec import encode_state
from sqs_cosim.experiment import load_experiment
from sqs_cosim.run_setup import make_controller, make_design

BATCH = 100       # datagrams per example
PER_RECIPE = 5    # datagrams per hypothesis draw
EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "1000"))  # 10^5 datagrams per case
KEY = bytes(range(32))
PERIOD_US = 10_000


ODD_VALUES = (math.nan, math.inf, -math.inf, 3.4e38, 1e30, 2.0, -1.5, 1.0, 0.5, 0.0, -0.0)


def _expand(templates: list[bytes], recipe: tuple[int, int, int, int]) -> list[bytes]:
    """One recipe drawn by hypothesis, as PER_RECIPE datagrams made by a generator it seeds:
    hypothesis chooses the kind of damage, the generator its many details (hypothesis draws
    are costly; the datagrams are cheap)."""
    kind, template, position, seed = recipe
    rng = random.Random(seed)
    base = templates[template % len(templates)]
    out = []
    for _ in range(PER_RECIPE):
        data = bytearray(base)
        if kind == 0:  # random bytes
            data = bytearray(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
        elif kind == 1:  # bits flipped, the first where hypothesis says
            data[position % len(data)] ^= 1 << rng.randrange(8)
            for _ in range(rng.randrange(3)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        elif kind == 2:  # truncated
            data = data[: max(1, (position + rng.randrange(8)) % len(data))]
        elif kind == 3:  # a genuine frame again (a replay), maybe glued to another
            data += templates[rng.randrange(len(templates))] if rng.random() < 0.5 else b""
        elif kind == 4:  # a well-formed unsigned setpoint with the right ids: odd stamp, odd values
            stamp = rng.choice((0, PERIOD_US, 2 * PERIOD_US, 10**12, 2**63, rng.getrandbits(40)))
            data = bytearray(Packer(1, 191).pack(messages.actuator_controls(
                stamp, [rng.choice(ODD_VALUES) for _ in range(rng.randint(8, 16))], True)))
        else:  # a well-formed state with the right ids and an odd stamp
            stamp = rng.choice((PERIOD_US, 3 * PERIOD_US, 10**12, rng.getrandbits(40)))
            state = encode_state(stamp, [rng.choice(ODD_VALUES)] * 3, [1.0, 0.0, 0.0, 0.0], [0.0] * 6)
            data = bytearray(Packer(1, 1).pack(messages.odometry(state)))
        out.append(bytes(data))
    return out


def recipes():
    recipe = st.tuples(st.integers(0, 5), st.integers(0, 3), st.integers(0, 300), st.integers(0, 2**32))
    return st.lists(recipe, min_size=BATCH // PER_RECIPE, max_size=BATCH // PER_RECIPE)


class Ends:
    """A connected vehicle (listening) and controller (listening too, so its peer can move)
    and the attacker's socket, all on 127.0.0.1."""

    def __init__(self, signed: bool):
        key = KEY if signed else None
        self.vehicle_link = Link(open_transport("udp:127.0.0.1:0"), 1, 1, {(1, 191)}, signing_key=key, link_id=1)
        self.vehicle = VehicleLink(self.vehicle_link, log=lambda text: None)
        self.controller_link = Link(open_transport("udp:127.0.0.1:0"), 1, 191, {(1, 1)}, signing_key=key, link_id=2)
        experiment = load_experiment().with_changes(duration_s=5.0)
        self.served = ControllerLink(self.controller_link, make_controller(experiment, make_design(experiment)),
                                     PERIOD_US, signed=signed)
        # Each end learns the other from one genuine message.
        self.controller_link.transport.peer = self.vehicle_link.transport.local_address
        self.controller_link.send(messages.controller_heartbeat())
        while not self.vehicle.connected:
            self.vehicle.poll(0.5)
        self.vehicle_link.send(messages.odometry(encode_state(0, [0.0] * 3, [1.0, 0.0, 0.0, 0.0], [0.0] * 6)))
        self._serve_once()
        assert self.served.stats.steps == 1
        self.attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.attacker.bind(("127.0.0.1", 0))
        self.templates = self._captured()

    def _captured(self) -> list[bytes]:
        """Genuine frames of both ends, delivered (so, to a signed link, replays from now on):
        what an attacker on the path holds, and what the mutations start from."""
        state = encode_state(2 * PERIOD_US, [1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0], [0.1] * 6)
        from_controller = [self.controller_link.pack(m) for m in (
            messages.actuator_controls(PERIOD_US, [0.1] * 8, True), messages.controller_heartbeat())]
        from_vehicle = [self.vehicle_link.pack(m) for m in (messages.odometry(state), messages.vehicle_heartbeat())]
        for data in from_controller:
            self.controller_link.send_bytes(data)
        for data in from_vehicle:
            self.vehicle_link.send_bytes(data)
        self.vehicle.poll(0.2)
        self._serve_once()
        return from_controller + from_vehicle

    def _serve_once(self):
        calls = []
        self.served.serve(lambda: calls.append(1) or len(calls) > 1)

    def attack(self, batch: list[bytes]) -> None:
        for data in batch:
            self.attacker.sendto(data, self.vehicle_link.transport.local_address)
            self.attacker.sendto(data, self.controller_link.transport.local_address)

    def close(self) -> None:
        self.attacker.close()
        self.vehicle_link.close()
        self.controller_link.close()


@pytest.mark.slow
@pytest.mark.parametrize("signed", [True, False], ids=["signed", "unsigned"])
def test_no_refused_datagram_moves_a_peer_a_stamp_or_a_command(signed):
    ends = Ends(signed)
    vehicle_peer, controller_peer = ends.vehicle_link.transport.peer, ends.controller_link.transport.peer
    vehicle_streams = dict(ends.vehicle_link._verifier.streams) if signed else None
    controller_streams = dict(ends.controller_link._verifier.streams) if signed else None
    sent = [0]

    @settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(batch_recipes=recipes())
    def one_batch(batch_recipes):
        batch = [data for recipe in batch_recipes for data in _expand(ends.templates, recipe)]
        before_packets = (ends.vehicle_link.counters.packets, ends.controller_link.counters.packets)
        last_stamp = ends.served._last_stamp
        ends.attack(batch)
        sent[0] += len(batch)
        setpoints = ends.vehicle.poll(0.0)
        ends._serve_once()
        assert ends.vehicle_link.transport.peer == vehicle_peer
        for _, commands, _ in setpoints:
            assert all(math.isfinite(c) and -1.0 <= c <= 1.0 for c in commands)
        if signed:  # nothing from the attacker is accepted, and no stream moved
            assert (ends.vehicle_link.counters.packets, ends.controller_link.counters.packets) == before_packets
            assert not setpoints and ends.served._last_stamp == last_stamp
            assert ends.vehicle_link._verifier.streams == vehicle_streams
            assert ends.controller_link._verifier.streams == controller_streams
            assert ends.controller_link.transport.peer == controller_peer
        else:  # a valid unsigned state may be taken, but never one beyond the lockstep step
            assert ends.served._last_stamp <= max(last_stamp, 0) + PERIOD_US

    try:
        one_batch()
    finally:
        ends.close()
    assert sent[0] >= EXAMPLES * BATCH
    counters = ends.vehicle_link.counters
    assert counters.bad_crc + counters.truncated + counters.garbage_bytes > 0  # the fuzz reached the parser
    if signed:
        assert counters.unsigned_refused > 0 and counters.bad_signature + counters.replayed > 0
    else:
        assert ends.vehicle.stats["non_finite_setpoints"] > 0 and ends.served.stats.unexpected_stamps > 0
