"""The law's output in what ArduSub accepts: MANUAL_CONTROL axes (`ManualControlMapper`) or
one PWM per thruster through RC passthrough (`PassthroughMapper`), with what each loses
counted (saturation, quantization).

MANUAL_CONTROL. The wrench the law's commands produce, tau = T f(u) (the configuration matrix,
the thrust curve f = F_max u|u|), is turned into ArduSub's six mixer inputs v (roll, pitch,
yaw, throttle, forward, lateral) through the vehicle's thrust capacity and the mixer's
geometry: motor i of the factor table M drives thruster m(i) with MOT_i_DIRECTION d_i (the
vehicle file's [ardusub] table), so the wrench of inputs v is A f(M v), A = T's columns
m(i) times d_i. Unsaturated, that is six equations in six unknowns; they are solved by
damped Newton steps from the least-squares fit of the law's own commands (M^T M = 4 I, so
v0 = M^T d u / 4). Then each input is clipped to what its axis can carry (roll and pitch +-1
through s and t; yaw, forward and lateral +-gain, throttle +-gain JS_THR_GAIN through x, y,
r in [-1000, 1000] and z in [0, 1000]: the joystick gain caps them), and made an integer axis
value whose PWM, after ArduSub's own truncation (`joystick.transform`), is the nearest
microsecond to 1500 + 400 v. ArduSub then samples the input at 50 Hz and mixes it with its
two groups normalised separately.

Passthrough. SERVO n follows RC(8 + n) one to one (SERVOn_FUNCTION = 50 + 8 + n), so motor
n's thruster m(n) gets PWM 1500 + 400 u_m(n), rounded to the microsecond, within 1100..1900;
no mixer and no MOT_n_DIRECTION act on it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...vehicle.params import VehicleParams
from .constants import RC_IGNORE, RC_RELEASE
from .joystick import F32, scales, transform
from .mixer import VECTORED_6DOF
from .table import require_ardusub_table

M = VECTORED_6DOF.astype(float)
AXES = ("roll", "pitch", "yaw", "throttle", "forward", "lateral")
NEWTON_STEPS = 6


@dataclasses.dataclass
class InputCounters:
    steps: int = 0
    # Clipped to what ArduSub's input can carry, after the law: not the law's own saturation of a
    # thruster command (`n_saturated`, summary.json's saturated_steps).
    clipped_steps: int = 0                         # steps with an axis (or a PWM) clipped to its limit
    clipped: dict = dataclasses.field(default_factory=lambda: {axis: 0 for axis in AXES})
    quantization_max_us: float = 0.0               # |PWM the vehicle makes - the PWM wanted|
    _sum_sq_us: float = 0.0
    _n_us: int = 0
    unsolved: int = 0                              # wrench not met to 1e-3 N by the Newton steps

    def quantized(self, errors_us) -> None:
        for e in errors_us:
            e = abs(float(e))
            self.quantization_max_us = max(self.quantization_max_us, e)
            self._sum_sq_us += e * e
            self._n_us += 1

    def as_dict(self) -> dict:
        rms = math.sqrt(self._sum_sq_us / self._n_us) if self._n_us else 0.0
        return {"steps": self.steps, "clipped_steps": self.clipped_steps, "clipped": dict(self.clipped),
                "quantization_rms_us": rms, "quantization_max_us": self.quantization_max_us,
                "unsolved": self.unsolved}


def _motor_map(vehicle: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    motors = require_ardusub_table(vehicle)
    return np.array(motors.motor_thruster) - 1, np.array(motors.motor_direction, dtype=float)


class ManualControlMapper:
    def __init__(self, vehicle: VehicleParams, gain: float, throttle_gain: float = 1.0):
        self.thruster, self.direction = _motor_map(vehicle)
        self.f_max = vehicle.max_thrust_n
        self.configuration = vehicle.configuration
        self.A = vehicle.configuration[:, self.thruster] * self.direction   # motor thrust -> wrench
        self.gain = F32(gain)
        self.throttle_gain = float(throttle_gain)
        g = float(self.gain)
        self.limits = np.array([1.0, 1.0, min(1.0, g), min(1.0, g * throttle_gain), min(1.0, g), min(1.0, g)])
        self.counters = InputCounters()

    # -- the wrench, into mixer inputs ---------------------------------------------------

    def wrench_of_inputs(self, v: np.ndarray) -> np.ndarray:
        o = M @ v
        return self.A @ (self.f_max * o * np.abs(o))

    def mixer_inputs(self, commands: np.ndarray) -> np.ndarray:
        """v (roll, pitch, yaw, throttle, forward, lateral) whose wrench is that of `commands`."""
        commands = np.asarray(commands, dtype=float)
        u = np.clip(commands, -1.0, 1.0)
        target = self.configuration @ (self.f_max * u * np.abs(u))
        v = M.T @ (self.direction * u[self.thruster]) / 4.0
        scale = 1.0 + np.abs(target).max()
        for _ in range(NEWTON_STEPS):
            o = M @ v
            residual = self.A @ (self.f_max * o * np.abs(o)) - target
            if np.abs(residual).max() < 1e-9 * scale:
                break
            J = self.A @ (2.0 * self.f_max * np.abs(o)[:, None] * M)
            JtJ = J.T @ J
            damping = 1e-9 * np.trace(JtJ) + 1e-12
            v = v - np.linalg.solve(JtJ + damping * np.eye(6), J.T @ residual)
        o = M @ v
        if np.abs(self.A @ (self.f_max * o * np.abs(o)) - target).max() > 1e-3:
            self.counters.unsolved += 1
        return v

    # -- mixer inputs, into MANUAL_CONTROL ---------------------------------------------

    def axes(self, v: np.ndarray) -> tuple[int, int, int, int, int, int]:
        """(x, y, z, r, s, t) for mixer inputs v, clipped and quantized (counted)."""
        counters = self.counters
        counters.steps += 1
        clipped = np.clip(v, -self.limits, self.limits)
        hit = np.abs(v) > self.limits + 1e-12
        if hit.any():
            counters.clipped_steps += 1
            for axis, was in zip(AXES, hit):
                counters.clipped[axis] += int(was)
        roll, pitch, yaw, throttle, forward, lateral = clipped
        rpy_scale, throttle_scale, throttle_base = scales(self.gain, self.throttle_gain)
        wanted = 400.0 * clipped                      # PWM offsets from 1500
        s = int(round(wanted[1]))
        t = int(round(wanted[0]))
        r = _axis_for(wanted[2], rpy_scale, 1500, -1000, 1000)
        x = _axis_for(wanted[4], rpy_scale, 1500, -1000, 1000)
        y = _axis_for(wanted[5], rpy_scale, 1500, -1000, 1000)
        z = _axis_for(wanted[3], throttle_scale, throttle_base, 0, 1000)
        rc = transform(x, y, z, r, s, t, self.gain, self.throttle_gain)
        made = np.array([rc.roll, rc.pitch, rc.yaw, rc.throttle, rc.forward, rc.lateral], dtype=float) - 1500.0
        counters.quantized(made - wanted)
        return x, y, z, r, s, t


def _axis_for(offset_us: float, scale: np.float32, base: int, low: int, high: int) -> int:
    """The integer axis value in [low, high] whose PWM, F32(axis) * scale + base truncated,
    is nearest to 1500 + offset_us (ties: the smaller axis magnitude)."""
    target = 1500.0 + offset_us
    guess = (target - base) / float(scale)
    best, best_error = None, math.inf
    for candidate in range(int(math.floor(guess)) - 3, int(math.ceil(guess)) + 4):
        axis = min(max(candidate, low), high)
        pwm = min(max(int(F32(axis) * scale + F32(base)), 1100), 1900)
        error = abs(pwm - target)
        if error < best_error - 1e-9 or (abs(error - best_error) <= 1e-9 and abs(axis) < abs(best)):
            best, best_error = axis, error
    return int(best)


class PassthroughMapper:
    def __init__(self, vehicle: VehicleParams):
        self.thruster, _ = _motor_map(vehicle)
        self.counters = InputCounters()

    def channels(self, commands: np.ndarray) -> list[int]:
        """RC_CHANNELS_OVERRIDE chan1..chan18: 1..8 ignored (UINT16_MAX), 9..16 the PWM of
        motors 1..8, 17 and 18 ignored (0)."""
        counters = self.counters
        counters.steps += 1
        wanted = 1500.0 + 400.0 * np.asarray(commands, dtype=float)[self.thruster]
        pwm = np.clip(np.rint(wanted), 1100, 1900).astype(int)
        if (np.abs(wanted - 1500.0) > 400.0 + 1e-9).any():
            counters.clipped_steps += 1
        counters.quantized(pwm - np.clip(wanted, 1100.0, 1900.0))
        return [RC_IGNORE] * 8 + pwm.tolist() + [0, 0]

    @staticmethod
    def neutral() -> list[int]:
        return [RC_IGNORE] * 8 + [1500] * 8 + [0, 0]

    @staticmethod
    def release() -> list[int]:
        return [RC_IGNORE] * 8 + [RC_RELEASE] * 8 + [0, 0]
