"""ArduSub's vectored-6DOF mixer (FRAME_CONFIG = 2, the BlueROV2 Heavy), its PWM and its
spool-up ramp, in float32 as on the autopilot.

Read at libraries/AP_Motors/AP_Motors6DOF.cpp (`setup_motors`, case SUB_FRAME_VECTORED_6DOF;
`output_armed_stabilizing_vectored_6dof`; `calc_thrust_to_pwm`; `output_to_motors`) and
libraries/AP_Motors/AP_MotorsMulticopter.cpp (`output_logic`, `update_throttle_filter`).

The mixer: throttle = 2 (thr - 0.5), clamped to +-throttle_thrust_max (the spool ramp). Two
groups are formed separately, the vertical one rpt_i = roll R_i + pitch P_i + throttle T_i and
the horizontal one yfl_i = yaw Y_i + forward F_i + lateral L_i; each is divided by its own
max(1, max_i |group_i|) (scaled down only when it saturates, its direction kept), and
out_i = clamp(MOT_i_DIRECTION (rpt_i / rpt_max + yfl_i / yfl_max), -1, 1).
PWM (4.2 and later) = 1500 + out (MOT_PWM_MAX - 1500) for out > 0, 1500 + out (1500 - MOT_PWM_MIN)
otherwise, truncated to int16. While disarmed, shut down or at ground idle, every motor is 1500.

Spool (MANUAL asks for THROTTLE_UNLIMITED once armed): SHUT_DOWN -> GROUND_IDLE, where the
spin-up ratio ramps 0 -> 1 over MOT_SPOOL_TIME with outputs at 1500; then SPOOLING_UP, where
throttle_thrust_max ramps from 0 until it reaches min(throttle, 1) (0.5 at neutral throttle),
limiting only the throttle axis; then THROTTLE_UNLIMITED. Each step is 1 / (MOT_SPOOL_TIME x
400 Hz) per main loop. (MOT_SAFE_DISARM = 0 by default: no safe-time wait after arming.)
"""

from __future__ import annotations

import enum

import numpy as np

F32 = np.float32

# Columns: roll, pitch, yaw, throttle, forward, lateral; rows: motors 1..8 (AP_Motors6DOF.cpp).
VECTORED_6DOF = np.array([
    [0, 0, 1, 0, -1, 1],
    [0, 0, -1, 0, -1, -1],
    [0, 0, -1, 0, 1, 1],
    [0, 0, 1, 0, 1, -1],
    [1, -1, 0, -1, 0, 0],
    [-1, -1, 0, -1, 0, 0],
    [1, 1, 0, -1, 0, 0],
    [-1, 1, 0, -1, 0, 0],
], dtype=np.float32)
AXES = ("roll", "pitch", "yaw", "throttle", "forward", "lateral")
N_MOTORS = 8
NEUTRAL_PWM = 1500
_FACTORS = [tuple(F32(v) for v in row) for row in VECTORED_6DOF]


def throttle_bidirectional(throttle: np.float32) -> np.float32:
    """get_throttle_bidirectional: the throttle filter (cutoff 0: a pass-through) keeps thr in
    [0, 1]; then 2 (thr - 0.5), clamped to +-1."""
    thr = F32(min(max(throttle, F32(0)), F32(1)))
    return F32(min(max(F32(2) * (thr - F32(0.5)), F32(-1)), F32(1)))


def mix(roll, pitch, yaw, throttle_bidir, forward, lateral, directions=(1,) * N_MOTORS,
        throttle_thrust_max: float = 1.0) -> tuple[list[np.float32], bool]:
    """Motor outputs in [-1, 1] of the vectored-6DOF mixer, and whether a group was scaled down.
    throttle_bidir: the throttle axis in [-1, 1] (`throttle_bidirectional`)."""
    roll, pitch, yaw, forward, lateral = (F32(v) for v in (roll, pitch, yaw, forward, lateral))
    limit = F32(throttle_thrust_max)
    throttle = F32(min(max(F32(throttle_bidir), -limit), limit))
    rpt = [roll * r + pitch * p + throttle * t for r, p, _, t, _, _ in _FACTORS]
    yfl = [yaw * y + forward * f + lateral * lat for _, _, y, _, f, lat in _FACTORS]
    rpt_max = max(F32(1), *(abs(v) for v in rpt))
    yfl_max = max(F32(1), *(abs(v) for v in yfl))
    out = [F32(min(max(F32(d) * (a / rpt_max + b / yfl_max), F32(-1)), F32(1)))
           for d, a, b in zip(directions, rpt, yfl)]
    return out, bool(rpt_max > 1 or yfl_max > 1)


def thrust_to_pwm(out: np.float32, pwm_min: int = 1100, pwm_max: int = 1900) -> int:
    """calc_thrust_to_pwm (4.2+): per-side spans from MOT_PWM_MIN/MAX, truncated to int16."""
    span = (pwm_max - NEUTRAL_PWM) if out > 0 else (NEUTRAL_PWM - pwm_min)
    return int(F32(NEUTRAL_PWM) + F32(out) * F32(span))


class Spool(enum.Enum):
    SHUT_DOWN = "shut_down"
    GROUND_IDLE = "ground_idle"
    SPOOLING_UP = "spooling_up"
    THROTTLE_UNLIMITED = "throttle_unlimited"
    SPOOLING_DOWN = "spooling_down"


class SpoolLogic:
    """AP_MotorsMulticopter::output_logic for a vehicle whose mode asks for THROTTLE_UNLIMITED
    when armed (MANUAL) and SHUT_DOWN when disarmed; stepped once per main loop."""

    def __init__(self, spool_time_s: float = 0.5, loop_hz: int = 400):
        self.state = Spool.SHUT_DOWN
        self.spin_up_ratio = F32(0)
        self.throttle_thrust_max = F32(0)
        self.set_spool_time(spool_time_s, loop_hz)

    def set_spool_time(self, spool_time_s: float, loop_hz: int = 400) -> None:
        spool_time = max(float(F32(spool_time_s)), 0.05)  # "prevent float exception"
        self.step = F32(1.0) / (F32(spool_time) * F32(loop_hz))

    def update(self, armed: bool, throttle: np.float32) -> None:
        """One main loop; throttle: get_throttle() in [0, 1]."""
        step = self.step
        if not armed:
            self.state = Spool.SHUT_DOWN
        state = self.state
        if state is Spool.SHUT_DOWN:
            if armed:
                self.state = Spool.GROUND_IDLE
                return
            self.spin_up_ratio = F32(0)
            self.throttle_thrust_max = F32(0)
        elif state is Spool.GROUND_IDLE:
            self.spin_up_ratio = F32(self.spin_up_ratio + step)
            if self.spin_up_ratio >= 1:
                self.spin_up_ratio = F32(1)
                self.state = Spool.SPOOLING_UP
            self.throttle_thrust_max = F32(0)
        elif state is Spool.SPOOLING_UP:
            self.spin_up_ratio = F32(1)
            self.throttle_thrust_max = F32(self.throttle_thrust_max + step)
            if self.throttle_thrust_max >= min(F32(throttle), F32(1)):
                self.throttle_thrust_max = F32(1)
                self.state = Spool.THROTTLE_UNLIMITED
        elif state is Spool.THROTTLE_UNLIMITED:
            self.throttle_thrust_max = F32(1)
        else:  # SPOOLING_DOWN: only entered when the mode stops asking for throttle (not in MANUAL)
            self.state = Spool.SPOOLING_UP

    @property
    def outputs_neutral(self) -> bool:
        """SHUT_DOWN and GROUND_IDLE write 1500 to every motor (AP_Motors6DOF::output_to_motors)."""
        return self.state in (Spool.SHUT_DOWN, Spool.GROUND_IDLE)
