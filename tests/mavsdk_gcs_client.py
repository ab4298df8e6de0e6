"""A ground-station client on mavsdk 4.x (its native library, no server process): it owns a
socket bound to 127.0.0.1:0 (UDP, or with --tcp a TCP listener that serves one connection),
prints {"port": P} (the port the kernel chose) as its first line, hands every byte to mavsdk
over a raw:// connection (and mavsdk's own packets back to their sender), waits for the
vehicle, records what the telemetry plugin reports and prints one JSON object as its last
line: as soon as each stream has SAMPLES samples (armed, custom_mode: once they have said
armed; flight_mode: once it has said something), or after TIMEOUT_S in all. Run as a subprocess by the tests so
the native library's threads stay out of pytest's process.

    python tests/mavsdk_gcs_client.py SAMPLES TIMEOUT_S [--tcp] [--streams NAME,NAME,...] [--linger S]

--linger S keeps the connection up for S seconds after the last line (or until the other end
closes it): a router such as MAVProxy stalls while it reconnects to an output that went away.

Streams: odometry, position_velocity_ned, attitude_quaternion (the default three), position,
heading, attitude_euler, armed, flight_mode (the telemetry plugin's), custom_mode (the
autopilot's HEARTBEAT as mavsdk's mavlink_direct plugin decodes it: custom_mode, base_mode).
"""

from __future__ import annotations

import argparse
import json
import select
import socket
import threading
import time

DEFAULT_STREAMS = ("odometry", "position_velocity_ned", "attitude_quaternion")


def _pump_udp(sock, sdk, sender: list, stop: threading.Event) -> None:
    while not stop.is_set():
        if select.select([sock], [], [], 0.05)[0]:
            data, source = sock.recvfrom(65536)
            if not sender:
                sender.append(source)
            sdk.pass_received_raw_bytes(data)


def _pump_tcp(server, sdk, connection: list, stop: threading.Event) -> None:
    while not stop.is_set() and not connection:
        if select.select([server], [], [], 0.05)[0]:
            client, _ = server.accept()
            connection.append(client)
    while not stop.is_set():
        if select.select([connection[0]], [], [], 0.05)[0]:
            data = connection[0].recv(65536)
            if not data:
                return
            sdk.pass_received_raw_bytes(data)


def main(samples: int, timeout_s: float, streams: tuple[str, ...], tcp: bool, linger_s: float = 0.0) -> int:
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mavlink_direct import MavlinkDirect
    from mavsdk.plugins.telemetry import Telemetry

    deadline = time.monotonic() + timeout_s
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    out: dict = {"connection": str(sdk.add_any_connection("raw://")), **{name: [] for name in streams}}
    lock = threading.Lock()
    peer: list = []  # UDP: the vehicle's address, once it has sent something; TCP: the connection
    stop = threading.Event()
    if tcp:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(("127.0.0.1", 0))
        sock.listen(1)
        pump = _pump_tcp
    else:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        pump = _pump_udp

    def to_vehicle(data: bytes) -> None:  # mavsdk's heartbeats and requests: back to the sender
        if peer:
            try:
                peer[0].sendall(data) if tcp else sock.sendto(data, peer[0])
            except OSError:
                pass

    sdk.subscribe_raw_bytes_to_be_sent(to_vehicle)
    threading.Thread(target=pump, args=(sock, sdk, peer, stop), daemon=True).start()
    print(json.dumps({"port": sock.getsockname()[1]}), flush=True)

    def finish(code: int) -> int:
        with lock:
            print(json.dumps(out), flush=True)
        end = time.monotonic() + linger_s
        while time.monotonic() < end and not (tcp and peer and peer[0].fileno() < 0):
            time.sleep(0.05)
        stop.set()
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

    def done(name: str) -> bool:
        if name == "armed":
            return True in out[name]
        if name == "flight_mode":
            return bool(out[name])
        if name == "custom_mode":  # until a heartbeat says armed
            return any(row[3] & 128 for row in out[name])
        return len(out[name]) >= samples

    def record(name: str, row) -> None:
        with lock:
            if not done(name) or name in ("armed", "flight_mode", "custom_mode"):
                if len(out[name]) < max(samples, 50):
                    out[name].append(row)
            if all(done(s) for s in streams):
                enough.set()

    subscriptions = {
        "odometry": lambda: telemetry.subscribe_odometry(lambda o, *_: record("odometry", [
            o.time_usec, o.position_body.x_m, o.position_body.y_m, o.position_body.z_m, o.q.w, o.q.x, o.q.y, o.q.z])),
        "position_velocity_ned": lambda: telemetry.subscribe_position_velocity_ned(
            lambda pv, *_: record("position_velocity_ned", [pv.position.north_m, pv.position.east_m,
                                                            pv.position.down_m])),
        "attitude_quaternion": lambda: telemetry.subscribe_attitude_quaternion(
            lambda q, *_: record("attitude_quaternion", [q.timestamp_us, q.w, q.x, q.y, q.z])),
        "position": lambda: telemetry.subscribe_position(lambda p, *_: record("position", [
            p.latitude_deg, p.longitude_deg, p.absolute_altitude_m, p.relative_altitude_m])),
        "heading": lambda: telemetry.subscribe_heading(lambda h, *_: record("heading", h.heading_deg)),
        "attitude_euler": lambda: telemetry.subscribe_attitude_euler(lambda e, *_: record("attitude_euler", [
            e.timestamp_us, e.roll_deg, e.pitch_deg, e.yaw_deg])),
        "armed": lambda: telemetry.subscribe_armed(lambda armed, *_: record("armed", bool(armed))),
        "flight_mode": lambda: telemetry.subscribe_flight_mode(lambda mode, *_: record("flight_mode", mode.name)),
        "custom_mode": lambda: direct.subscribe_message("HEARTBEAT", lambda m, *_: record("custom_mode", [
            m.system_id, m.component_id, json.loads(m.fields_json).get("custom_mode"),
            json.loads(m.fields_json).get("base_mode")]) if (m.system_id, m.component_id) == (1, 1) else None),
    }
    direct = MavlinkDirect(system) if "custom_mode" in streams else None
    for name in streams:
        subscriptions[name]()
    if not enough.wait(max(0.0, deadline - time.monotonic())):
        out["error"] = f"not every stream complete within {timeout_s:g} s ({', '.join(streams)})"
        return finish(1)
    return finish(0)


if __name__ == "__main__":
    import os

    parser = argparse.ArgumentParser()
    parser.add_argument("samples", type=int)
    parser.add_argument("timeout_s", type=float)
    parser.add_argument("--tcp", action="store_true")
    parser.add_argument("--streams", default=",".join(DEFAULT_STREAMS))
    parser.add_argument("--linger", type=float, default=0.0)
    args = parser.parse_args()
    code = main(args.samples, args.timeout_s, tuple(args.streams.split(",")), args.tcp, args.linger)
    os._exit(code)  # the native library's threads: no teardown at interpreter exit
