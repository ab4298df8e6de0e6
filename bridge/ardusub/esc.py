"""From ArduSub's servo outputs to the plant's thruster commands: what the ESCs between them do.

One rule for both ends that see ArduSub's outputs: the emulated ArduSub (`autopilot`) and the
plant behind real ArduSub SITL's JSON physics link (`bridge.sitl`). Motor n (the SERVO n
output) drives the plant thruster the vehicle file's [ardusub] table names for it, with
command (PWM - 1500) / 400 over an ESC's 1100-1900 us range; PWM 0 (no pulse) is 0.
MOT_n_DIRECTION is not applied here: ArduSub applies it inside its mixer, before the PWM,
as on the real vehicle (libraries/AP_Motors/AP_Motors6DOF.cpp).
"""

from __future__ import annotations

from typing import Sequence

ESC_NEUTRAL_US = 1500
ESC_HALF_RANGE_US = 400.0


def esc_command(pwm_us: int) -> float:
    """The normalized thruster command of one PWM, in [-1, 1]; 0 for no pulse (PWM 0)."""
    if pwm_us == 0:
        return 0.0
    return min(1.0, max(-1.0, (pwm_us - ESC_NEUTRAL_US) / ESC_HALF_RANGE_US))


def thruster_commands(servo_pwm_us: Sequence[int], motor_thruster: Sequence[int], n_thrusters: int) -> list[float]:
    """The plant's commands (thruster k at index k - 1) from the servo outputs 1.. (motor n is
    output n); thrusters no motor drives get 0."""
    commands = [0.0] * n_thrusters
    for n, thruster in enumerate(motor_thruster, start=1):
        commands[thruster - 1] = esc_command(servo_pwm_us[n - 1])
    return commands
