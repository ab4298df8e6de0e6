"""A ground-station client on mavsdk 4.x (its native library, no server process): listen
on udpin://127.0.0.1:PORT, wait for the vehicle, record what its telemetry plugin reports,
print one JSON object. Run as a subprocess by the tests so the native library's threads
stay out of pytest's process.

    python tests/mavsdk_gcs_client.py PORT LISTEN_S
"""

from __future__ import annotations

import json
import sys
import threading
import time


def main(port: int, listen_s: float) -> int:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.telemetry import Telemetry

    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    result = sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    out: dict = {"connection": str(result), "odometry": [], "position_velocity_ned": [], "attitude_quaternion": []}
    system = sdk.first_autopilot(30.0)
    if system is None:
        out["error"] = "no autopilot seen"
        print(json.dumps(out))
        return 1
    out["vehicle_type"] = system.vehicle_type().name
    out["autopilot_type"] = system.autopilot_type().name
    out["system_id"] = system.get_system_id()
    telemetry = Telemetry(system)
    lock = threading.Lock()

    def on_odometry(o, *_):
        with lock:
            out["odometry"].append([o.time_usec, o.position_body.x_m, o.position_body.y_m, o.position_body.z_m,
                                    o.q.w, o.q.x, o.q.y, o.q.z])

    def on_pv(pv, *_):
        with lock:
            out["position_velocity_ned"].append([pv.position.north_m, pv.position.east_m, pv.position.down_m])

    def on_q(q, *_):
        with lock:
            out["attitude_quaternion"].append([q.timestamp_us, q.w, q.x, q.y, q.z])

    telemetry.subscribe_odometry(on_odometry)
    telemetry.subscribe_position_velocity_ned(on_pv)
    telemetry.subscribe_attitude_quaternion(on_q)
    deadline = time.monotonic() + listen_s
    while time.monotonic() < deadline:
        time.sleep(0.1)
    with lock:
        print(json.dumps(out))
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    import os

    code = main(int(sys.argv[1]), float(sys.argv[2]))
    os._exit(code)  # the native library's threads: no teardown at interpreter exit
