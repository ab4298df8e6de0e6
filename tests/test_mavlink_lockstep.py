"""MAVLink lockstep between two processes on loopback: the same trajectory as in-process,
bit for bit, through a lossy relay, under adversarial input, with and without signing; the
launcher's results folder, tlog, and clean-up."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time

import pytest
from mavlink_tools import (
    PYTHON,
    Relay,
    assert_same_trajectory,
    children_of,
    frame,
    in_process_reference,
    launched_run,
    port_is_free,
    start_controller,
    start_plant,
)
from pymavlink.dialects.v20 import common as mavlink2

from sqs_cosim.plots import read_result

pytestmark = pytest.mark.processes

DURATION = "3"
SUMMARY_KEYS = {"mode", "complete", "steps", "sim_time_s", "wall_time_s", "real_time_factor", "gamma", "Gamma",
                "rms_position_error_m", "rms_position_error_final_third_m", "max_position_error_m",
                "final_position_error_m", "rms_attitude_error_rad", "saturated_steps", "clamped_steps"}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return in_process_reference(tmp_path_factory, DURATION)


def test_run_over_mavlink_equals_in_process_and_leaves_nothing_behind(tmp_path, reference):
    out = tmp_path / "mavlink"
    tlog = tmp_path / "plant.tlog"
    result = subprocess.run(PYTHON + ["run", "--duration", DURATION, "--out", str(out), "--tlog", str(tlog)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "mavlink-lockstep run of helix: 300 steps" in result.stdout
    assert_same_trajectory(reference / "result.csv", out / "result.csv")
    summary = json.loads((out / "summary.json").read_text())
    in_process = json.loads((reference / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary) and summary["mode"] == "mavlink-lockstep" and summary["complete"] is True
    for key in ("steps", "rms_position_error_m", "max_position_error_m", "final_position_error_m",
                "rms_attitude_error_rad", "saturated_steps", "clamped_steps", "gamma"):
        assert summary[key] == in_process[key], key
    assert summary["theta_hat_final"] == in_process["theta_hat_final"]  # the controller's own, float64
    link = summary["link"]
    assert link["setpoints"] == 300 and link["dropped"] == 0 and link["controller"]["steps"] == 300
    # A clean loopback run loses no send; the plant's heartbeats before the controller's first
    # packet had nowhere to go (send_no_peer, docs/results.md), the controller's end always had one.
    assert link["send_dropped"] == 0 == link["controller"]["send_dropped"] == link["controller"]["send_no_peer"]
    assert summary["processes"] == {"plant": {"exit": 0}, "controller": {"exit": 0}}
    for name in ("tracking.png", "errors.png", "design.npz", "plant.log", "controller.log"):
        assert (out / name).stat().st_size > 0
    # Both children are gone (no orphans) and the plant's port is released.
    pids = json.loads((out / "processes.json").read_text())
    for pid in pids.values():
        assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split()[2] == "Z"
    port = int(link["url"].rsplit(":", 1)[1]) if link["url"].rsplit(":", 1)[1] != "0" else None
    if port:
        assert port_is_free(port)

    # The tlog, read back by pymavlink's own mavlogdump.py: every state and setpoint, in order.
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                           "ODOMETRY,HIL_ACTUATOR_CONTROLS", "--format", "json", str(tlog)],
                          capture_output=True, text=True, timeout=120)
    if dump.returncode != 0 or not dump.stdout.strip():  # older layouts ship it as a script only
        dump = subprocess.run([os.path.join(os.path.dirname(sys.executable), "mavlogdump.py"), "--types",
                               "ODOMETRY,HIL_ACTUATOR_CONTROLS", "--format", "json", str(tlog)],
                              capture_output=True, text=True, timeout=120)
    records = [json.loads(line) for line in dump.stdout.splitlines() if line.startswith("{")]
    kinds = [(r["meta"]["type"], r["data"]["time_usec"]) for r in records]
    expected = []
    for k in range(300):
        expected += [("ODOMETRY", k * 10_000), ("HIL_ACTUATOR_CONTROLS", k * 10_000)]
    assert kinds == expected
    rows = read_result(out / "result.csv")
    first_state = records[0]["data"]
    assert first_state["x"] == pytest.approx(rows["x"][0], abs=1e-6)
    assert records[1]["data"]["controls"][:8] == pytest.approx(list(rows[f"thruster_cmd_{k}"][0] for k in range(1, 9)))


def test_lockstep_through_a_lossy_relay_gives_the_same_trajectory(tmp_path, reference, procs):
    plant, port = start_plant(procs, tmp_path / "lossy", "--duration", DURATION, "--retry-ms", "20")
    # Duplicates and delays at 10 %: a stale state at the controller needs a copy of state k
    # to arrive after state k+1, about 0.02 per step, so ~6 in 300 steps (none: p ~ 0.002).
    relay = Relay(port, drop=0.05, duplicate=0.1, reorder=0.05, delay=0.1, seed=7)
    try:
        controller = start_controller(procs, relay.port, tmp_path / "controller.log", "--duration", DURATION,
                                      "--report", str(tmp_path / "controller.json"))
        assert plant.wait(120) == 0, (tmp_path / "lossy.plant.log").read_text()
        assert controller.wait(30) == 0
    finally:
        relay.close()
    assert_same_trajectory(reference / "result.csv", tmp_path / "lossy" / "result.csv")
    counts = relay.counts
    assert counts["dropped"] >= 10 and counts["duplicated"] >= 10 and counts["reordered"] >= 10 and counts["delayed"] >= 10
    link = json.loads((tmp_path / "lossy" / "summary.json").read_text())["link"]
    report = json.loads((tmp_path / "controller.json").read_text())
    assert link["state_resends"] > 0 and link["stale_setpoints"] > 0  # losses re-asked, duplicates dropped
    assert report["steps"] == 300 and report["answers_repeated"] > 0 and report["stale_states"] > 0


# -- adversarial input ---------------------------------------------------------------

class Attacker:
    """Waits until traffic flows, then throws a fixed batch of bad input at both sides.
    `sent` counts each kind."""

    def __init__(self, relay: Relay, plant_port: int, signed_key: bytes | None):
        self.relay = relay
        self.plant_port = plant_port
        self.key = signed_key
        self.sent: dict[str, int] = {}
        self.captured: dict[str, list[bytes]] = {"to_plant": [], "to_controller": []}
        original = relay._send

        def capture(direction, data):  # the relay's genuine traffic, for replays
            if len(self.captured[direction]) < 40:
                self.captured[direction].append(data)
            original(direction, data)

        relay._send = capture
        self.thread = threading.Thread(target=self._attack, daemon=True)
        self.thread.start()

    def _count(self, kind, n=1):
        self.sent[kind] = self.sent.get(kind, 0) + n

    def _attack(self):
        deadline = time.monotonic() + 60
        while min(len(v) for v in self.captured.values()) < 40:
            if time.monotonic() > deadline:
                return
            time.sleep(0.002)
        rng = random.Random(3)
        import socket

        off_path = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        off_path.bind(("127.0.0.1", 0))
        state = mavlink2.MAVLink_odometry_message(
            10**12, 1, 12, float("nan"), 0, 0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [float("nan")] * 21, [float("nan")] * 21)
        setpoint_nan = mavlink2.MAVLink_hil_actuator_controls_message(10_000, [float("nan")] + [0.0] * 15, 0, 1)
        setpoint_huge = mavlink2.MAVLink_hil_actuator_controls_message(10_000, [0.5] * 16, 0, 1)
        for _ in range(5):
            for direction, genuine in self.captured.items():
                victim = self.relay.inject
                victim(direction, bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))))
                self._count("garbage")
                good = genuine[rng.randrange(len(genuine))]
                victim(direction, good[: rng.randint(1, len(good) - 1)])
                self._count("truncated")
                flipped = bytearray(good)
                flipped[12 + rng.randrange(20)] ^= 1 << rng.randrange(8)  # inside the payload
                victim(direction, bytes(flipped))
                self._count("bit_flipped")
                # An old genuine state or setpoint, replayed (HEARTBEATs and fingerprints, which
                # the first packets include, would not count as stale). A setpoint's datagram
                # starts with its DEBUG_FLOAT_ARRAY.
                old = [p for p in genuine[:20] if p[0] == 0xFD and p[7] | p[8] << 8 | p[9] << 16 in (
                    mavlink2.MAVLINK_MSG_ID_ODOMETRY, mavlink2.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY)]
                victim(direction, old[rng.randrange(len(old))])
                self._count("replayed")
                victim(direction, bytes(5000))
                self._count("oversize")
                wrong = frame(setpoint_huge if direction == "to_plant" else state, 42, 42, key=self.key,
                               timestamp=None if self.key is None else 10**13)
                victim(direction, wrong)
                self._count("wrong_ids")
            off_path.sendto(bytes(rng.getrandbits(8) for _ in range(100)), ("127.0.0.1", self.plant_port))
            self._count("off_path")
            if self.key is None:  # right ids, impossible values
                self.relay.inject("to_plant", frame(setpoint_nan, 1, 191))
                self.relay.inject("to_controller", frame(state, 1, 1))
                self._count("non_finite")
            else:
                forged_key = bytes(32)
                future = 2**47  # far future: it must not lock the genuine stream out
                self.relay.inject("to_plant", frame(setpoint_huge, 1, 191, key=forged_key, timestamp=future))
                self.relay.inject("to_controller", frame(state, 1, 1, key=forged_key, timestamp=future, link_id=1))
                self._count("forged")
                self.relay.inject("to_plant", frame(setpoint_huge, 1, 191))
                self.relay.inject("to_controller", frame(state, 1, 1))
                self._count("unsigned")
                self.relay.inject("to_plant", frame(setpoint_huge, 1, 191, mav1=True))
                self._count("mavlink1")
            time.sleep(0.002)
        off_path.close()


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_adversarial_input_changes_nothing_and_is_counted(tmp_path, reference, procs, signed):
    extra = ["--duration", DURATION]
    key = None
    if signed:
        key = bytes(range(32))
        (tmp_path / "key").write_bytes(key)
        extra += ["--signing-key-file", str(tmp_path / "key")]
    plant, port = start_plant(procs, tmp_path / "attacked", *extra, "--retry-ms", "20")
    relay = Relay(port)
    attacker = Attacker(relay, port, key)
    try:
        controller = start_controller(procs, relay.port, tmp_path / "controller.log", *extra,
                                      "--report", str(tmp_path / "controller.json"))
        assert plant.wait(120) == 0, (tmp_path / "attacked.plant.log").read_text()
        assert controller.wait(30) == 0
        attacker.thread.join(10)
    finally:
        relay.close()
    assert attacker.sent.get("garbage") == 10, "the attack did not run during the run"
    assert_same_trajectory(reference / "result.csv", tmp_path / "attacked" / "result.csv")
    plant_link = json.loads((tmp_path / "attacked" / "summary.json").read_text())["link"]
    controller_link = json.loads((tmp_path / "controller.json").read_text())
    sent = attacker.sent
    for side in (plant_link, controller_link):
        assert side["oversize_datagrams"] >= sent["oversize"] / 2
        assert side["garbage_bytes"] > 0
        assert side["truncated"] + side["bad_crc"] + side["bad_header"] >= sent["truncated"] / 2
        assert side["bad_crc"] >= sent["bit_flipped"] / 2
        assert side["wrong_ids"] >= sent["wrong_ids"] / 2
    assert plant_link["oversize_datagrams"] == controller_link["oversize_datagrams"] == 5
    assert plant_link["wrong_ids"] >= 5 and controller_link["wrong_ids"] >= 5
    if signed:
        for side in (plant_link, controller_link):
            assert side["bad_signature"] >= 5 and side["unsigned_refused"] >= 5 and side["replayed"] >= 5
        assert plant_link["mavlink1_refused"] == 5
    else:
        # The forged state is stamped 10^12 us: beyond any lockstep stamp, dropped before its NaN is read.
        assert plant_link["non_finite_setpoints"] == 5 and controller_link["unexpected_stamps"] == 5
        assert plant_link["stale_setpoints"] >= 5 and controller_link["stale_states"] >= 5  # the replays


def test_launcher_reports_a_dead_plant_and_stops_the_controller(tmp_path):
    out = tmp_path / "dies"
    with launched_run(out, "--duration", "600") as (launcher, pids):
        deadline = time.monotonic() + 60
        while not (out / "result.csv").exists() or (out / "result.csv").stat().st_size < 200_000:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        os.kill(pids["plant"], signal.SIGKILL)
        _, stderr = launcher.communicate(timeout=60)
    assert launcher.returncode == 1
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "plant process died (killed by SIGKILL)" in lines[0], stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["processes"]["plant"]["died"] == "killed by SIGKILL"
    assert read_result(out / "result.csv")["time"].size > 100  # the rows written before the kill
    assert not children_of(launcher.pid)
    for pid in pids.values():
        assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split()[2] == "Z"
