"""The message mapping of the generic sqs-cosim profile, apart from any transport.

    plant -> controller   ODOMETRY (#331): frame LOCAL_NED, child BODY_FRD, position (m),
                          quaternion (w, x, y, z), body velocities (m/s), body rates (rad/s),
                          covariances with a NaN first element (= unknown)
    controller -> plant   HIL_ACTUATOR_CONTROLS (#93): controls[0..7] thruster commands in
                          [-1, 1], time_usec echoing the state it answers, flags bit 0 =
                          lockstep; DEBUG_FLOAT_ARRAY (#350) "sqs_ctrl" with the same stamp
                          (n_saturated and the adaptive estimate theta_hat, for the results)
    both                  HEARTBEAT (#0) at 1 Hz; the plant as MAV_TYPE_SUBMARINE, the
                          controller as MAV_TYPE_ONBOARD_CONTROLLER
    plant -> GCS          HEARTBEAT, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ODOMETRY

Values go through `bridge.state_codec`: exactly the float32 quantization the in-process
mode applies. The MAVLink 2 `common` dialect is imported explicitly (no MAVLINK20 globals).
A profile for another autopilot (ArduSub's MANUAL_CONTROL, PX4's HIL_* set) is another
module with these functions.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from sqs_cosim.vehicle.kinematics import rotation_body_to_ned

from .state_codec import StateMessage, encode_state

N_CONTROLS = 16
NAN_COVARIANCE = [math.nan] + [0.0] * 20
DIAGNOSTICS_NAME = b"sqs_ctrl"
LOCKSTEP_FLAG = mavlink2.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
ARMED_HIL_MODE = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED | mavlink2.MAV_MODE_FLAG_HIL_ENABLED

ODOMETRY = mavlink2.MAVLINK_MSG_ID_ODOMETRY
HIL_ACTUATOR_CONTROLS = mavlink2.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
DEBUG_FLOAT_ARRAY = mavlink2.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY
HEARTBEAT = mavlink2.MAVLINK_MSG_ID_HEARTBEAT

VEHICLE_TYPE = mavlink2.MAV_TYPE_SUBMARINE
CONTROLLER_TYPE = mavlink2.MAV_TYPE_ONBOARD_CONTROLLER


def heartbeat(mav_type: int, autopilot: int, system_status: int = mavlink2.MAV_STATE_ACTIVE,
              base_mode: int = 0):
    return mavlink2.MAVLink_heartbeat_message(mav_type, autopilot, base_mode, 0, system_status, 3)


def vehicle_heartbeat(system_status: int = mavlink2.MAV_STATE_ACTIVE):
    """The plant: a submarine with a generic autopilot (what a GCS needs to show a vehicle)."""
    return heartbeat(VEHICLE_TYPE, mavlink2.MAV_AUTOPILOT_GENERIC, system_status,
                     ARMED_HIL_MODE | mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)


def controller_heartbeat(system_status: int = mavlink2.MAV_STATE_ACTIVE):
    return heartbeat(CONTROLLER_TYPE, mavlink2.MAV_AUTOPILOT_INVALID, system_status)


def odometry(state: StateMessage):
    p, q, v, w = (a.tolist() for a in (state.position_ned_m, state.quaternion_wxyz,
                                        state.velocity_body_m_s, state.rates_body_rad_s))
    return mavlink2.MAVLink_odometry_message(
        state.time_usec, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD,
        p[0], p[1], p[2], q, v[0], v[1], v[2], w[0], w[1], w[2],
        NAN_COVARIANCE, NAN_COVARIANCE, 0, mavlink2.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100,
    )


def state_from_odometry(msg) -> StateMessage | None:
    """The state an ODOMETRY carries, or None if its frames are not ours or a value is not finite."""
    if msg.frame_id != mavlink2.MAV_FRAME_LOCAL_NED or msg.child_frame_id != mavlink2.MAV_FRAME_BODY_FRD:
        return None
    values = (msg.x, msg.y, msg.z, *msg.q, msg.vx, msg.vy, msg.vz, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if not all(map(math.isfinite, values)):
        return None
    return encode_state(msg.time_usec, values[0:3], values[3:7], values[7:13])


def actuator_controls(time_usec: int, commands, lockstep: bool):
    """commands: float32-quantized thruster commands (at most 16)."""
    controls = list(commands) + [0.0] * (N_CONTROLS - len(commands))
    return mavlink2.MAVLink_hil_actuator_controls_message(
        time_usec, controls, ARMED_HIL_MODE, LOCKSTEP_FLAG if lockstep else 0)


def commands_from_actuator_controls(msg, n: int) -> tuple[np.ndarray | None, bool]:
    """(commands, clamped): the first n controls clamped to [-1, 1]; None if one is not finite."""
    values = msg.controls[:n]
    if not all(map(math.isfinite, values)):
        return None, False
    clamped = max(values) > 1.0 or min(values) < -1.0
    if clamped:
        values = [min(1.0, max(-1.0, v)) for v in values]
    return np.array(values), clamped


@dataclasses.dataclass(frozen=True)
class RemoteOutput:
    """What the remote controller reports of a step (for result.csv's diagnostic columns)."""

    theta_hat: np.ndarray
    n_saturated: int


def diagnostics(time_usec: int, n_saturated: int, theta_hat) -> object:
    data = [float(n_saturated)] + [float(x) for x in theta_hat]
    if len(data) > 58:
        raise ValueError("theta_hat does not fit a DEBUG_FLOAT_ARRAY")
    data += [0.0] * (58 - len(data))
    return mavlink2.MAVLink_debug_float_array_message(time_usec, DIAGNOSTICS_NAME, 0, data)


def output_from_diagnostics(msg, n_theta: int) -> RemoteOutput | None:
    name = msg.name.encode("ascii", "replace") if isinstance(msg.name, str) else msg.name
    if name != DIAGNOSTICS_NAME:
        return None
    data = msg.data[: 1 + n_theta]
    if not all(map(math.isfinite, data)):
        return None
    return RemoteOutput(theta_hat=np.array(data[1:]), n_saturated=int(data[0]))


# -- ground station stream -------------------------------------------------------------

def attitude_quaternion(time_boot_ms: int, state: StateMessage):
    q, w = state.quaternion_wxyz.tolist(), state.rates_body_rad_s.tolist()
    return mavlink2.MAVLink_attitude_quaternion_message(time_boot_ms, q[0], q[1], q[2], q[3], w[0], w[1], w[2],
                                                        [0.0, 0.0, 0.0, 0.0])


def local_position_ned(time_boot_ms: int, state: StateMessage, euler: np.ndarray):
    """Position and NED velocity (R(euler) times the body velocity)."""
    p = state.position_ned_m.tolist()
    v = (rotation_body_to_ned(*euler) @ state.velocity_body_m_s.astype(float)).tolist()
    return mavlink2.MAVLink_local_position_ned_message(time_boot_ms, p[0], p[1], p[2], v[0], v[1], v[2])


def command_ack(command: int, result: int, target_system: int, target_component: int):
    return mavlink2.MAVLink_command_ack_message(command, result, 0, 0, target_system, target_component)
