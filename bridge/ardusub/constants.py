"""ArduSub's numbers, as read at the ArduPilot sources (file named with each group).

Ids and enums that MAVLink's `common` dialect defines are taken from it; what is ArduSub's
own (mode numbers, SERVOn_FUNCTION values, loop rates) is written out here.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

# HEARTBEAT (ArduSub/GCS_MAVLink_Sub.cpp: frame_type, base_mode, custom_mode, vehicle_system_status)
MAV_TYPE_SUBMARINE = mavlink2.MAV_TYPE_SUBMARINE                      # 12
MAV_AUTOPILOT_ARDUPILOTMEGA = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA    # 3
AUTOPILOT_COMPONENT = mavlink2.MAV_COMP_ID_AUTOPILOT1                 # 1
BASE_MODE_ALWAYS = (mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED | mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                    | mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)       # 16 + 64 + 1 = 81
BASE_MODE_GUIDED = mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED              # in AUTO, GUIDED, CIRCLE, POSHOLD
BASE_MODE_ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED                 # 128

# Flight modes (ArduSub/Parameters.cpp FLTMODE values; ArduSub/mode.h Mode::Number)
MODES = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "CIRCLE": 7, "SURFACE": 9,
    "POSHOLD": 16, "MANUAL": 19, "MOTOR_DETECT": 20, "SURFTRAK": 21,
}
MODE_NAMES = {number: name for name, number in MODES.items()}
MANUAL = MODES["MANUAL"]
GUIDED_MODES = frozenset(MODES[name] for name in ("AUTO", "GUIDED", "CIRCLE", "POSHOLD"))

# Arming (MAV_CMD_COMPONENT_ARM_DISARM, GCS_Common.cpp): param2 = 21196 forces it past the checks
ARM_FORCE_MAGIC = 21196.0

# SERVOn_FUNCTION values (libraries/SRV_Channel/SRV_Channel.h): motors 1..8 are 33..40,
# RCIN1..RCIN16 are 51..66 (RCINk = 50 + k), RCPassThru (RCn to SERVOn) is 1, Disabled 0.
SERVO_DISABLED = 0
SERVO_RC_PASSTHRU = 1
SERVO_MOTOR1 = 33
SERVO_RCIN1 = 51
N_SERVOS = 16
N_RC_CHANNELS = 18  # RC_CHANNELS_OVERRIDE carries 18 (libraries/GCS_MAVLink/GCS_Common.cpp)


def servo_motor(n: int) -> int:
    """SERVOn_FUNCTION of motor n (1-based)."""
    return SERVO_MOTOR1 + n - 1


def servo_rcin(k: int) -> int:
    """SERVOn_FUNCTION of RCINk (1-based): the output follows RC channel k."""
    return SERVO_RCIN1 + k - 1


# RC channel order of the pilot axes (ArduSub/radio.cpp, RCMAP_* defaults): 1-based
RC_PITCH, RC_ROLL, RC_THROTTLE, RC_YAW, RC_FORWARD, RC_LATERAL = 1, 2, 3, 4, 5, 6
# RC_CHANNELS_OVERRIDE (GCS_Common.cpp handle_rc_channels_override): channels 1-8 ignore
# UINT16_MAX; channels 9-18 ignore 0 and UINT16_MAX, and UINT16_MAX - 1 releases the channel.
RC_IGNORE = 0xFFFF
RC_RELEASE = 0xFFFE

# Timing (ArduSub/ArduSub.cpp scheduler table; ArduSub/config.h)
MAIN_LOOP_HZ = 400          # MAIN_LOOP_RATE: the mode and the mixer
RC_READ_HZ = 50             # rc().read_input() in fifty_hz_loop: pilot input is sampled at 50 Hz
PILOT_FAILSAFE_HZ = 50      # failsafe_pilot_input_check, in fifty_hz_loop too
GCS_FAILSAFE_HZ = 10 / 3    # failsafe_gcs_check at 3.3 Hz
GCS_WARN_PERIOD_MS = 30000  # "MYGCS: %u, heartbeat lost" every 30 s while lost
HEARTBEAT_PERIOD_MS = 1000

# STATUSTEXT as ArduSub sends it (ArduSub/failsafe.cpp)
TEXT_LOST_MANUAL_CONTROL = "Lost manual control"            # MAV_SEVERITY_CRITICAL
TEXT_GCS_LOST = "MYGCS: {sysid}, heartbeat lost"            # MAV_SEVERITY_WARNING
# Only in SITL builds (ArduSub/motors.cpp, init_arm_motors / init_disarm_motors)
TEXT_ARMING_SITL = "Arming motors"
TEXT_DISARMING_SITL = "Disarming motors"

# The version the emulation reports (AUTOPILOT_VERSION, the banner): the ArduSub 4.5 series,
# whose parameter names (SYSID_MYGCS, SYSID_THISMAV) it uses; official release type 255.
FIRMWARE_VERSION = (4, 5, 0)
FIRMWARE_NAME = "ArduSub V4.5.0 (emulated by sqs-cosim)"
FRAME_BANNER = "Frame: VECTORED_6DOF"
