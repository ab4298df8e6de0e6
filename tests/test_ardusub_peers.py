"""Third-party peers with the ArduSub profile: MAVProxy routing between the emulated ArduSub
and the controller as a surface station's router would, with a mavsdk ground station on the
same router that sees a SUBMARINE with an ArduPilot autopilot, its armed state and its flight
mode. No port is guessed: every listener binds 127.0.0.1:0 and reports the port it got, and
MAVProxy connects to all of them as a TCP client."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mavlink_tools import PYTHON, wait_for_file
from test_mavlink_peers import _first_line

HERE = Path(__file__).resolve().parent

pytestmark = [pytest.mark.slow, pytest.mark.processes]


def test_ardusub_through_mavproxy_with_a_mavsdk_ground_station_on_the_router(tmp_path, procs):
    mavproxy = Path(sys.executable).with_name("mavproxy.py")
    assert mavproxy.exists(), "the test extra installs mavproxy"
    common = ["--autopilot", "ardusub", "--realtime", "2", "--duration", "8"]
    log = tmp_path / "mavsdk.log"
    with open(log, "wb") as handle:
        client = subprocess.Popen([sys.executable, str(HERE / "mavsdk_gcs_client.py"), "5", "60", "--tcp",
                                   "--streams", "armed,flight_mode,custom_mode,attitude_euler", "--linger", "60"],
                                  stdout=subprocess.PIPE, stderr=handle, stdin=subprocess.DEVNULL, text=True)
    procs.started.append(client)
    mavsdk_port = json.loads(_first_line(client, 60, log))["port"]
    out = tmp_path / "routed"
    plant = procs.start(PYTHON + ["plant", "--link", "tcpin:127.0.0.1:0", "--port-file", str(tmp_path / "plant.port"),
                                  "--no-plots", "--out", str(out), "--tlog", str(tmp_path / "plant.tlog"), *common],
                        tmp_path / "plant.log")
    controller = procs.start(PYTHON + ["controller", "--link", "tcpin:127.0.0.1:0", "--port-file",
                                       str(tmp_path / "controller.port"), "--report", str(tmp_path / "controller.json"),
                                       *common], tmp_path / "controller.log")
    plant_port = int(wait_for_file(tmp_path / "plant.port", 60, plant).rsplit(":", 1)[1])
    controller_port = int(wait_for_file(tmp_path / "controller.port", 60, controller).rsplit(":", 1)[1])
    # --streamrate=-1: MAVProxy must not ask for streams itself; its REQUEST_DATA_STREAM ALL
    # would reset the controller's 100 Hz message intervals (ArduPilot applies ALL to every message)
    procs.start([sys.executable, str(mavproxy), f"--master=tcp:127.0.0.1:{plant_port}",
                 f"--out=tcp:127.0.0.1:{controller_port}", f"--out=tcp:127.0.0.1:{mavsdk_port}", "--daemon",
                 "--non-interactive", "--default-modules=", f"--state-basedir={tmp_path}", "--streamrate=-1",
                 "--nowait"], tmp_path / "mavproxy.log", cwd=tmp_path)

    def logs() -> str:
        return "".join((tmp_path / name).read_text() for name in ("plant.log", "controller.log", "mavproxy.log"))

    assert plant.wait(120) == 0, logs()
    assert controller.wait(30) == 0, logs()
    seen = json.loads(_first_line(client, 30, log))  # its result; it lingers on the router until killed
    assert "error" not in seen, (seen, log.read_text()[-2000:])
    assert (seen["vehicle_type"], seen["autopilot_type"], seen["system_id"]) == ("SUBMARINE", "ARDUPILOT", 1)
    assert True in seen["armed"]
    # mavsdk's telemetry plugin has no names for ArduSub's modes (it says UNKNOWN); the mode is
    # the HEARTBEAT's custom_mode, which mavsdk decodes: 19, MANUAL (SUB_MODE_MANUAL)
    assert seen["flight_mode"] and set(seen["flight_mode"]) <= {"UNKNOWN", "MANUAL"}
    assert {(system, component, mode) for system, component, mode, _ in seen["custom_mode"]} == {(1, 1, 19)}
    assert 209 in {base for *_, base in seen["custom_mode"]}  # armed, MANUAL
    assert len(seen["attitude_euler"]) == 5
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["mode"] == "ardusub-manual_control"
    controller_report = json.loads((tmp_path / "controller.json").read_text())
    assert controller_report["steps"] > 400 and controller_report["stream_method"] == "SET_MESSAGE_INTERVAL"
    assert summary["rms_position_error_final_third_m"] < 0.02
