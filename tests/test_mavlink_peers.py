"""Third-party MAVLink peers on loopback: MAVProxy (PyPI `mavproxy`) routing between the
plant and the controller, and a ground station built on mavsdk 4.x reading the plant's
--gcs stream."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sqs_cosim.cli import main
from sqs_cosim.plots import read_result
from sqs_cosim.vehicle.kinematics import euler_to_quaternion

from mavlink_tools import PYTHON, Processes, assert_same_trajectory

HERE = Path(__file__).resolve().parent


def free_udp_port() -> int:
    """For a third-party program that cannot report the port it bound (bind 0, read, close)."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    return port


@pytest.fixture
def procs():
    processes = Processes()
    yield processes
    processes.close()


def test_lockstep_routed_through_mavproxy_gives_the_same_trajectory(tmp_path, procs):
    mavproxy = Path(sys.executable).with_name("mavproxy.py")
    assert mavproxy.exists(), "the test extra installs mavproxy"
    reference = tmp_path / "in_process"
    assert main(["run", "--in-process", "--duration", "3", "--no-plots", "--out", str(reference)]) == 0
    master, out_port = free_udp_port(), free_udp_port()
    procs.start([sys.executable, str(mavproxy), f"--master=udpin:127.0.0.1:{master}",
                 f"--out=udpin:127.0.0.1:{out_port}", "--daemon", "--non-interactive", "--default-modules=",
                 f"--state-basedir={tmp_path}", "--streamrate=-1", "--nowait"],
                tmp_path / "mavproxy.log", cwd=tmp_path)
    out = tmp_path / "routed"
    plant = procs.start(PYTHON + ["plant", "--link", f"udpout:127.0.0.1:{master}", "--duration", "3", "--no-plots",
                                  "--out", str(out), "--connect-timeout-s", "60"], tmp_path / "plant.log")
    controller = procs.start(PYTHON + ["controller", "--link", f"udpout:127.0.0.1:{out_port}", "--duration", "3",
                                       "--report", str(tmp_path / "controller.json")], tmp_path / "controller.log")
    assert plant.wait(120) == 0, (tmp_path / "plant.log").read_text() + (tmp_path / "mavproxy.log").read_text()
    assert controller.wait(30) == 0
    assert_same_trajectory(reference / "result.csv", out / "result.csv")
    link = json.loads((out / "summary.json").read_text())["link"]
    assert link["setpoints"] == 300 and link["dropped"] == link["wrong_ids"]  # MAVProxy's own HEARTBEATs at most


def test_mavsdk_ground_station_sees_a_submarine_and_its_telemetry_matches_result_csv(tmp_path, procs):
    gcs_port = free_udp_port()
    client = subprocess.Popen([sys.executable, str(HERE / "mavsdk_gcs_client.py"), str(gcs_port), "10"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out = tmp_path / "gcs"
        run = subprocess.run(PYTHON + ["run", "--duration", "30", "--no-plots", "--out", str(out),
                                       "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--gcs-rate-hz", "20"],
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        stdout, stderr = client.communicate(timeout=60)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait()
    seen = json.loads(stdout.strip().splitlines()[-1])
    assert seen.get("vehicle_type") == "SUBMARINE" and seen["system_id"] == 1, stderr[-2000:]
    rows = read_result(out / "result.csv")
    index = {round(t * 1e6): i for i, t in enumerate(rows["time"])}
    assert len(seen["odometry"]) >= 5 and len(seen["attitude_quaternion"]) >= 5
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
    summary = json.loads((out / "summary.json").read_text())
    assert summary["link"]["gcs"]["samples_sent"] >= 5
    assert summary["real_time_factor"] > 2  # the stream did not hold the lockstep loop to wall time
