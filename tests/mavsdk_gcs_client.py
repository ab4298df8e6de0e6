"""A ground-station client on mavsdk 4.x (its native library, no server process): it owns
a UDP socket bound to 127.0.0.1:0, prints {"port": P} (the port the kernel chose) as its
first line, hands every datagram to mavsdk over a raw:// connection (and mavsdk's own
packets back to their sender), waits for the vehicle, records what the telemetry plugin
reports and prints one JSON object as its last line: as soon as each stream has SAMPLES
samples, or after TIMEOUT_S in all. Run as a subprocess by the tests so the native
library's threads stay out of pytest's process.

    python tests/mavsdk_gcs_client.py SAMPLES TIMEOUT_S
"""

from __future__ import annotations

import json
import select
import socket
import sys
import threading
import time

STREAMS = ("odometry", "position_velocity_ned", "attitude_quaternion")


def main(samples: int, timeout_s: float) -> int:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.telemetry import Telemetry

    deadline = time.monotonic() + timeout_s
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    out: dict = {"connection": str(sdk.add_any_connection("raw://")), **{name: [] for name in STREAMS}}
    lock = threading.Lock()
    sender: list = []  # the vehicle's address, once it has sent something
    stop = threading.Event()

    def to_vehicle(data: bytes) -> None:  # mavsdk's heartbeats and requests: back to the sender
        if sender:
            try:
                sock.sendto(data, sender[0])
            except OSError:
                pass

    sdk.subscribe_raw_bytes_to_be_sent(to_vehicle)

    def pump() -> None:
        while not stop.is_set():
            if select.select([sock], [], [], 0.05)[0]:
                data, source = sock.recvfrom(65536)
                if not sender:
                    sender.append(source)
                sdk.pass_received_raw_bytes(data)

    threading.Thread(target=pump, daemon=True).start()
    print(json.dumps({"port": sock.getsockname()[1]}), flush=True)

    def finish(code: int) -> int:
        stop.set()
        with lock:
            print(json.dumps(out), flush=True)
        return code

    system = sdk.first_autopilot(max(0.1, deadline - time.monotonic()))
    if system is None:
        out["error"] = "no autopilot seen"
        return finish(1)
    out["vehicle_type"] = system.vehicle_type().name
    out["autopilot_type"] = system.autopilot_type().name
    out["system_id"] = system.get_system_id()
    telemetry = Telemetry(system)
    enough = threading.Event()

    def record(name: str, row: list) -> None:
        with lock:
            if len(out[name]) < samples:
                out[name].append(row)
            if all(len(out[s]) >= samples for s in STREAMS):
                enough.set()

    telemetry.subscribe_odometry(lambda o, *_: record("odometry", [
        o.time_usec, o.position_body.x_m, o.position_body.y_m, o.position_body.z_m, o.q.w, o.q.x, o.q.y, o.q.z]))
    telemetry.subscribe_position_velocity_ned(lambda pv, *_: record("position_velocity_ned", [
        pv.position.north_m, pv.position.east_m, pv.position.down_m]))
    telemetry.subscribe_attitude_quaternion(lambda q, *_: record("attitude_quaternion", [
        q.timestamp_us, q.w, q.x, q.y, q.z]))
    if not enough.wait(max(0.0, deadline - time.monotonic())):
        out["error"] = f"fewer than {samples} samples of each stream within {timeout_s:g} s"
        return finish(1)
    return finish(0)


if __name__ == "__main__":
    import os

    code = main(int(sys.argv[1]), float(sys.argv[2]))
    os._exit(code)  # the native library's threads: no teardown at interpreter exit
