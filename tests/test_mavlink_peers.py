"""Third-party MAVLink peers on loopback: MAVProxy (PyPI `mavproxy`) routing between the
plant and the controller, and a ground station built on mavsdk 4.x reading the plant's
--gcs stream. No port is guessed: every socket a test talks to is bound to 127.0.0.1:0 by
the program that owns it, which reports the port the kernel chose."""

from __future__ import annotations

import json
import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mavlink_tools import PYTHON, assert_same_trajectory, wait_for_file

from sqs_cosim.bridge.messages import LOCATION_SCALING_FACTOR, GeoOrigin
from sqs_cosim.cli import main
from sqs_cosim.plots import read_result
from sqs_cosim.vehicle.kinematics import euler_to_quaternion

HERE = Path(__file__).resolve().parent

pytestmark = pytest.mark.processes
GENERIC_STREAMS = ("odometry", "attitude_quaternion", "position_velocity_ned", "position", "heading", "attitude_euler")
ORIGIN = (47.3769, 8.5417, 406.0)  # a place and altitude of our choice (not the default)


def _reported_port(port_file: Path, process: subprocess.Popen) -> int:
    """The port a side bound with PORT 0, from its --port-file (HOST:PORT)."""
    return int(wait_for_file(port_file, 60, process).rsplit(":", 1)[1])


def test_lockstep_routed_through_mavproxy_gives_the_same_trajectory(tmp_path, procs):
    mavproxy = Path(sys.executable).with_name("mavproxy.py")
    assert mavproxy.exists(), "the test extra installs mavproxy"
    reference = tmp_path / "in_process"
    assert main(["run", "--in-process", "--duration", "3", "--no-plots", "--out", str(reference)]) == 0
    # MAVProxy cannot report a port it binds (it prints only the URL it was given), so it
    # binds none: each side listens on 127.0.0.1 port 0 and reports the port the kernel chose
    # (--port-file), and MAVProxy connects to both as a TCP client. Not UDP: MAVProxy's
    # udpin would need a guessed port; its udpout socket is never bound, so the kernel binds
    # it to 0.0.0.0 (beyond loopback) at the first send; and with both UDP ends listening
    # neither would speak first (MAVProxy sends nothing of its own to an --out, and a side
    # answers only a source it has accepted a message from).
    out = tmp_path / "routed"
    plant = procs.start(PYTHON + ["plant", "--link", "tcpin:127.0.0.1:0", "--port-file", str(tmp_path / "plant.port"),
                                  "--duration", "3", "--no-plots", "--out", str(out), "--connect-timeout-s", "60"],
                        tmp_path / "plant.log")
    controller = procs.start(PYTHON + ["controller", "--link", "tcpin:127.0.0.1:0",
                                       "--port-file", str(tmp_path / "controller.port"), "--duration", "3",
                                       "--report", str(tmp_path / "controller.json")], tmp_path / "controller.log")
    plant_port = _reported_port(tmp_path / "plant.port", plant)
    controller_port = _reported_port(tmp_path / "controller.port", controller)
    procs.start([sys.executable, str(mavproxy), f"--master=tcp:127.0.0.1:{plant_port}",
                 f"--out=tcp:127.0.0.1:{controller_port}", "--daemon", "--non-interactive", "--default-modules=",
                 f"--state-basedir={tmp_path}", "--streamrate=-1", "--nowait"],
                tmp_path / "mavproxy.log", cwd=tmp_path)

    def logs() -> str:
        return "".join((tmp_path / name).read_text() for name in ("plant.log", "controller.log", "mavproxy.log"))

    assert plant.wait(120) == 0, logs()
    assert controller.wait(30) == 0, logs()
    assert_same_trajectory(reference / "result.csv", out / "result.csv")
    link = json.loads((out / "summary.json").read_text())["link"]
    assert link["setpoints"] == 300 and link["dropped"] == link["wrong_ids"]  # MAVProxy's own HEARTBEATs at most
    assert json.loads((tmp_path / "controller.json").read_text())["steps"] == 300


def _first_line(process: subprocess.Popen, timeout_s: float, log: Path) -> str:
    """The first line of a text-mode stdout pipe, waiting at most timeout_s for it."""
    deadline = time.monotonic() + timeout_s
    while not select.select([process.stdout], [], [], 0.1)[0]:
        assert process.poll() is None, f"exited ({process.returncode}): {log.read_text()[-2000:]}"
        assert time.monotonic() < deadline, f"no first line within {timeout_s} s"
    return process.stdout.readline()


def test_mavsdk_ground_station_sees_a_submarine_and_its_telemetry_matches_result_csv(tmp_path):
    # The client binds its own socket (port 0) and prints the port first; it leaves as soon
    # as it has SAMPLES of every stream (at most TIMEOUT_S in all).
    samples, timeout_s = 10, 60
    log = tmp_path / "mavsdk.log"  # a file, not a pipe: the library's logging cannot fill it and block
    with open(log, "wb") as handle:
        client = subprocess.Popen([sys.executable, str(HERE / "mavsdk_gcs_client.py"), str(samples), str(timeout_s),
                                   "--streams", ",".join(GENERIC_STREAMS)],
                                  stdout=subprocess.PIPE, stderr=handle, stdin=subprocess.DEVNULL, text=True)
    try:
        gcs_port = json.loads(_first_line(client, 60, log))["port"]
        out = tmp_path / "gcs"
        run = subprocess.run(PYTHON + ["run", "--duration", "30", "--no-plots", "--out", str(out),
                                       "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--gcs-rate-hz", "20",
                                       "--origin", ",".join(map(str, ORIGIN))],
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        stdout, _ = client.communicate(timeout=timeout_s + 30)
    finally:
        if client.poll() is None:
            client.kill()
            client.communicate()
    seen = json.loads(stdout.strip().splitlines()[-1])
    assert client.returncode == 0 and "error" not in seen, (seen.get("error"), log.read_text()[-2000:])
    assert seen["vehicle_type"] == "SUBMARINE" and seen["system_id"] == 1
    rows = read_result(out / "result.csv")
    index = {round(t * 1e6): i for i, t in enumerate(rows["time"])}
    assert all(len(seen[name]) == samples for name in GENERIC_STREAMS)
    for time_usec, x, y, z, *q in seen["odometry"]:
        i = index[time_usec]
        np.testing.assert_allclose([x, y, z], [rows["x"][i], rows["y"][i], rows["z"][i]], atol=2e-6)
        expected = euler_to_quaternion(rows["phi"][i], rows["theta"][i], rows["psi"][i])
        np.testing.assert_allclose(q, expected, atol=1e-6)
    for time_us, *q in seen["attitude_quaternion"]:
        i = index[time_us]
        np.testing.assert_allclose(q, euler_to_quaternion(rows["phi"][i], rows["theta"][i], rows["psi"][i]), atol=1e-6)
    positions = np.stack([rows["x"], rows["y"], rows["z"]], axis=1)
    for north, east, down in seen["position_velocity_ned"]:  # no stamp: it is one of the rows
        assert np.min(np.linalg.norm(positions - [north, east, down], axis=1)) < 2e-6
    # GLOBAL_POSITION_INT from the origin (1e-7 degree and millimetre steps), its heading, and ATTITUDE
    origin = GeoOrigin(*ORIGIN)
    for latitude, longitude, altitude, relative in seen["position"]:
        north = (latitude - origin.latitude_deg) * 1e7 * LOCATION_SCALING_FACTOR
        east = (longitude - origin.longitude_deg) * 1e7 * LOCATION_SCALING_FACTOR * np.cos(np.radians(ORIGIN[0]))
        i = int(np.argmin(np.hypot(rows["x"] - north, rows["y"] - east)))
        assert np.hypot(rows["x"][i] - north, rows["y"][i] - east) < 0.02
        assert abs(relative + rows["z"][i]) < 0.002 and abs(altitude - (ORIGIN[2] - rows["z"][i])) < 0.002
    headings = np.degrees(np.mod(rows["psi"], 2 * np.pi))
    for heading in seen["heading"]:
        assert np.min(np.abs(headings - heading)) < 0.011  # centidegrees
    for time_us, roll, pitch, yaw in seen["attitude_euler"]:
        i = index[time_us]
        expected = np.degrees([rows["phi"][i], rows["theta"][i], np.remainder(rows["psi"][i] + np.pi, 2 * np.pi) - np.pi])
        np.testing.assert_allclose([roll, pitch, yaw], expected, atol=1e-3)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["link"]["gcs"]["samples_sent"] >= 5
    assert summary["real_time_factor"] > 2  # the stream did not hold the lockstep loop to wall time
