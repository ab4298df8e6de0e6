"""ArduSub's pilot input, in ArduSub's own arithmetic: MANUAL_CONTROL becomes RC override PWM
(the joystick transform), and MANUAL mode turns RC PWM into the mixer's normalised inputs.

Read at ArduSub/joystick.cpp (`Sub::init_joystick`, `Sub::transform_manual_control_to_rc_override`,
the 4.5 handler with s and t), ArduSub/mode_manual.cpp (`ModeManual::run`) and
libraries/RC_Channel/RC_Channel.cpp (`norm_input`). The transform, per RC channel (1-based):

    RC1 pitch    s + pitchTrim + 1500          integer sum, wrapped to int16, clamped 1100..1900
    RC2 roll     t + rollTrim + 1500
    RC3 throttle z * throttleScale + throttleBase
    RC4 yaw      r * rpyScale + 1500
    RC5 forward  x * rpyScale + 1500
    RC6 lateral  y * rpyScale + 1500

with rpyScale = 0.4 gain and throttleScale = 0.8 gain JS_THR_GAIN (computed in double, stored
as float), throttleBase = int16(1500 - 500 throttleScale): so z is neutral at 500. Each float
sum is truncated towards zero to int16, then clamped: x = 999 at gain 0.5 gives 1699, not 1700.
s and t are raw microseconds, not scaled by the gain. enabled_extensions is never read, and no
axis is checked: INT16_MAX ("axis unused" in the MAVLink spec) is a value like any other
(x = 32767 is full forward) and s = 32767 wraps to a negative int16 (full nose down). Trims
and input hold are 0 and off here, as they are until a joystick button changes them; buttons
are not emulated.

MANUAL mode (4.5): roll, pitch, forward and lateral are `norm_input` of RC2, RC1, RC5, RC6;
yaw is norm_input(RC4) * ACRO_YAW_P / ACRO_YAW_P (x 1 at the default); throttle is
norm_input(RC3), in 0..1 with RC3_TRIM = 1100 (ArduSub's default, set in Sub::load_parameters).
norm_input has no dead zone: (p - trim) / (trim - min) below trim, (p - trim) / (max - trim)
above, clamped to +-1. Everything is float32 as on the autopilot (numpy float32 scalars).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

F32 = np.float32
ACRO_YAW_P = F32(4.5)  # ArduSub/config.h; the parameter's default equals it, so yaw is norm_input x 1
PWM_MIN, PWM_MAX, PWM_CENTER = 1100, 1900, 1500


def wrap_int16(value: int) -> int:
    """An int converted to int16_t (two's complement wrap), as C does."""
    return (int(value) + 0x8000) % 0x10000 - 0x8000


def float_to_int16(value) -> int:
    """A float converted to int16_t: truncated towards zero; beyond int16's range the
    conversion is undefined in C, taken here as the truncated value wrapped (what an int32
    conversion followed by a narrowing does)."""
    return wrap_int16(int(value))


def constrain_int16(value: int, low: int, high: int) -> int:
    return low if value < low else high if value > high else value


class RcOverride(NamedTuple):
    """The RC override PWM of a MANUAL_CONTROL: RC1..RC6 (pitch, roll, throttle, yaw, forward, lateral)."""

    pitch: int
    roll: int
    throttle: int
    yaw: int
    forward: int
    lateral: int


def initial_gain(gain_default: float, gain_min: float, gain_max: float, gain_steps: int) -> np.float32:
    """The pilot gain at boot (Sub::init_joystick): JS_GAIN_DEFAULT clamped to [JS_GAIN_MIN,
    JS_GAIN_MAX] (or the step nearest their middle), then to [0.1, 1]."""
    default, low, high = F32(gain_default), F32(gain_min), F32(gain_max)
    steps = max(1, int(gain_steps))
    if steps == 1 or (float(default) < float(high) + 0.01 and float(default) > float(low) - 0.01):
        gain = min(max(default, low), high)
    else:
        gain = F32(low + F32(steps // 2 - 1) * (high - low) / F32(steps - 1))
    return F32(min(max(float(gain), 0.1), 1.0))


def scales(gain: np.float32, throttle_gain: float) -> tuple[np.float32, np.float32, int]:
    """(rpyScale, throttleScale, throttleBase): `float rpyScale = 0.4*gain;` and `0.8*gain*g.throttle_gain`
    are double products stored as float; `int16_t throttleBase = 1500-500*throttleScale;` is float."""
    rpy_scale = F32(0.4 * float(gain))
    throttle_scale = F32(0.8 * float(gain) * float(F32(throttle_gain)))
    throttle_base = float_to_int16(F32(1500) - F32(500) * throttle_scale)
    return rpy_scale, throttle_scale, throttle_base


def transform(x: int, y: int, z: int, r: int, s: int, t: int, gain: np.float32,
              throttle_gain: float = 1.0) -> RcOverride:
    """MANUAL_CONTROL axes (int16 each) to the RC1..RC6 override PWM, exactly as ArduSub."""
    rpy_scale, throttle_scale, throttle_base = scales(gain, throttle_gain)
    x, y, z, r = wrap_int16(x), wrap_int16(y), wrap_int16(z), wrap_int16(r)

    def scaled(axis: int, scale: np.float32, base: int) -> int:
        return constrain_int16(float_to_int16(F32(axis) * scale + F32(base)), PWM_MIN, PWM_MAX)

    return RcOverride(
        pitch=constrain_int16(wrap_int16(wrap_int16(s) + PWM_CENTER), PWM_MIN, PWM_MAX),
        roll=constrain_int16(wrap_int16(wrap_int16(t) + PWM_CENTER), PWM_MIN, PWM_MAX),
        throttle=scaled(z, throttle_scale, throttle_base),
        yaw=scaled(r, rpy_scale, PWM_CENTER),
        forward=scaled(x, rpy_scale, PWM_CENTER),
        lateral=scaled(y, rpy_scale, PWM_CENTER),
    )


class RcCalibration(NamedTuple):
    """RCn_MIN, RCn_TRIM, RCn_MAX, RCn_REVERSED of one channel."""

    minimum: int
    trim: int
    maximum: int
    reversed: bool = False


def norm_input(radio_in: int, rc: RcCalibration) -> np.float32:
    """RC_Channel::norm_input: PWM to [-1, 1] about the trim, no dead zone."""
    sign = F32(-1) if rc.reversed else F32(1)
    if radio_in < rc.trim:
        if rc.minimum >= rc.trim:
            return F32(0)
        value = sign * F32(radio_in - rc.trim) / F32(rc.trim - rc.minimum)
    else:
        if rc.maximum <= rc.trim:
            return F32(0)
        value = sign * F32(radio_in - rc.trim) / F32(rc.maximum - rc.trim)
    return F32(min(max(value, F32(-1)), F32(1)))


class PilotInputs(NamedTuple):
    """What ModeManual::run hands the motors: roll, pitch, yaw, forward, lateral in [-1, 1]
    and throttle in [0, 1] (set_throttle; the mixer takes 2 (throttle - 0.5))."""

    roll: np.float32
    pitch: np.float32
    yaw: np.float32
    throttle: np.float32
    forward: np.float32
    lateral: np.float32


def manual_mode_inputs(radio_in, calibration, acro_yaw_p: float = float(ACRO_YAW_P)) -> PilotInputs:
    """radio_in and calibration: indexable by RC channel number - 1 (RC1..RC6 used)."""
    def norm(channel: int) -> np.float32:
        return norm_input(radio_in[channel - 1], calibration[channel - 1])

    yaw = F32(norm(4) * F32(acro_yaw_p)) / ACRO_YAW_P
    return PilotInputs(roll=norm(2), pitch=norm(1), yaw=F32(yaw), throttle=norm(3), forward=norm(5),
                       lateral=norm(6))
