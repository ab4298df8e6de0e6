"""ArduSub's joystick transform and vectored-6DOF mixer, against the factor table and the worked
examples read at the ArduPilot sources (ArduSub/joystick.cpp, libraries/AP_Motors/AP_Motors6DOF.cpp),
and the vehicle file's ArduSub motor table against both numberings' geometry."""

from __future__ import annotations

import numpy as np
import pytest

from sqs_cosim.bridge.ardusub.joystick import (
    F32,
    RcCalibration,
    initial_gain,
    manual_mode_inputs,
    norm_input,
    scales,
    transform,
)
from sqs_cosim.bridge.ardusub.mixer import VECTORED_6DOF, Spool, SpoolLogic, mix, throttle_bidirectional, thrust_to_pwm
from sqs_cosim.vehicle.vehicle_file import load_vehicle

# ArduSub 4.5's calibration: every RCn 1100..1900 about 1500, but RC3_TRIM 1100 (Sub::load_parameters)
CALIBRATION = [RcCalibration(1100, 1100 if n == 3 else 1500, 1900) for n in range(1, 7)]

# The factor table as AP_Motors6DOF.cpp's setup_motors gives it (roll pitch yaw throttle forward lateral)
TABLE = [
    (0, 0, 1, 0, -1, 1), (0, 0, -1, 0, -1, -1), (0, 0, -1, 0, 1, 1), (0, 0, 1, 0, 1, -1),
    (1, -1, 0, -1, 0, 0), (-1, -1, 0, -1, 0, 0), (1, 1, 0, -1, 0, 0), (-1, 1, 0, -1, 0, 0),
]


def pwm_of(x=0, y=0, z=500, r=0, s=0, t=0, gain=0.5, directions=(1,) * 8, throttle_gain=1.0):
    """MANUAL_CONTROL through the whole chain, fully spooled up: the eight motors' PWM."""
    rc = transform(x, y, z, r, s, t, F32(gain), throttle_gain)
    inputs = manual_mode_inputs(list(rc), CALIBRATION)
    out, _ = mix(inputs.roll, inputs.pitch, inputs.yaw, throttle_bidirectional(inputs.throttle), inputs.forward,
                 inputs.lateral, directions)
    return [thrust_to_pwm(o) for o in out]


def test_the_factor_table_is_ardusubs_and_its_columns_are_orthogonal():
    assert VECTORED_6DOF.tolist() == [list(map(float, row)) for row in TABLE]
    np.testing.assert_array_equal(VECTORED_6DOF.T @ VECTORED_6DOF, 4 * np.eye(6))


@pytest.mark.parametrize("axes, expected", [
    (dict(), [1500] * 8),                                                    # neutral: z at 500
    (dict(x=1000), [1300, 1300, 1700, 1700] + [1500] * 4),
    (dict(r=1000), [1700, 1300, 1300, 1700] + [1500] * 4),
    (dict(z=1000), [1500] * 4 + [1300] * 4),                                 # up: the verticals at 1300
    (dict(z=0), [1500] * 4 + [1700] * 4),
    (dict(s=400), [1500] * 4 + [1100, 1100, 1900, 1900]),                    # pitch: raw us, not scaled
    (dict(t=400), [1500] * 4 + [1900, 1100, 1900, 1100]),                    # roll
    (dict(x=1000, r=1000, gain=1.0), [1500, 1100, 1500, 1900] + [1500] * 4),  # the yfl group divided by 2
])
def test_worked_examples(axes, expected):
    assert pwm_of(**axes) == expected


def test_the_transform_truncates_scales_by_the_gain_and_takes_every_int16_as_a_value():
    gain = F32(0.5)
    rpy, throttle_scale, base = scales(gain, 1.0)
    assert (float(rpy), float(throttle_scale), base) == (float(F32(0.2)), float(F32(0.4)), 1300)
    assert transform(999, 0, 500, 0, 0, 0, gain).forward == 1699          # truncated, not rounded
    assert transform(-999, 0, 500, 0, 0, 0, gain).forward == 1300         # the sum 1300.2 is truncated
    assert transform(32767, 0, 500, 0, 0, 0, gain).forward == 1900        # INT16_MAX "unused": full forward
    assert transform(0, 0, 500, 0, 32767, 0, gain).pitch == 1100          # s wraps to int16: full nose down
    assert transform(2000, 0, -500, 0, 0, 0, gain)[2:5] == (1100, 1500, 1900)  # beyond +-1000: not clamped first
    rc = transform(1000, 1000, 1000, 1000, 400, 400, gain)
    assert rc == (1900, 1900, 1700, 1700, 1700, 1700)  # s, t full; x, y, z, r at half: the gain caps them
    assert transform(0, 0, 500, 0, 600, -600, gain)[:2] == (1900, 1100)


def test_norm_input_has_no_dead_zone_and_the_throttle_is_neutral_at_1500():
    rc = RcCalibration(1100, 1500, 1900)
    assert [float(norm_input(p, rc)) for p in (1100, 1499, 1500, 1501, 1900, 2000)] == \
        [-1.0, float(F32(-1) / F32(400)), 0.0, float(F32(1) / F32(400)), 1.0, 1.0]
    throttle = RcCalibration(1100, 1100, 1900)
    assert float(throttle_bidirectional(norm_input(1500, throttle))) == 0.0
    assert float(throttle_bidirectional(norm_input(1100, throttle))) == -1.0   # RC3 at its trim: full down
    assert float(throttle_bidirectional(norm_input(1700, throttle))) == 0.5


def test_the_gain_at_boot_is_js_gain_default_within_its_limits():
    assert float(initial_gain(0.5, 0.25, 1.0, 4)) == 0.5
    assert float(initial_gain(0.8, 0.25, 1.0, 1)) == float(F32(0.8))
    assert float(initial_gain(2.0, 0.25, 1.0, 1)) == 1.0


def test_the_two_groups_are_normalised_separately():
    # full pitch and full climb at gain 1 saturate the vertical group (|rpt| = 2): it is halved,
    # direction kept; forward at 0.5 in the horizontal group is untouched
    out, normalized = mix(0, 1, 0, 1, 0.5, 0)
    assert normalized
    assert [float(v) for v in out] == [-0.5, -0.5, 0.5, 0.5, -1.0, -1.0, 0.0, 0.0]
    out, normalized = mix(0, 0.5, 0, 0.25, 0.5, 0)
    assert not normalized and [float(v) for v in out] == [-0.5, -0.5, 0.5, 0.5, -0.75, -0.75, 0.25, 0.25]


def test_motor_directions_reverse_single_motors():
    assert pwm_of(x=1000, directions=(-1, 1, 1, 1, 1, 1, 1, -1)) == [1700, 1300, 1700, 1700] + [1500] * 4
    assert pwm_of(z=1000, directions=(1, 1, 1, 1, -1, 1, 1, 1)) == [1500] * 4 + [1700, 1300, 1300, 1300]


def test_pwm_spans_and_truncation():
    assert [thrust_to_pwm(F32(v)) for v in (-1, -0.5, 0, 0.5, 1)] == [1100, 1300, 1500, 1700, 1900]
    assert thrust_to_pwm(F32(0.4999)) == 1699 and thrust_to_pwm(F32(-0.4999)) == 1300
    assert thrust_to_pwm(F32(1), 1000, 2000) == 2000


def test_spool_up_half_a_second_at_ground_idle_then_the_throttle_ramp():
    spool = SpoolLogic(spool_time_s=0.5)
    spool.update(True, F32(0.5))
    assert spool.state is Spool.GROUND_IDLE
    loops = 0
    while spool.state is Spool.GROUND_IDLE:
        assert spool.outputs_neutral
        spool.update(True, F32(0.5))
        loops += 1
    assert spool.state is Spool.SPOOLING_UP and 199 <= loops <= 201      # 0.5 s at 400 Hz
    loops = 0
    while spool.state is Spool.SPOOLING_UP:
        assert 0 <= float(spool.throttle_thrust_max) <= 0.5 + 1e-6
        spool.update(True, F32(0.5))
        loops += 1
    assert spool.state is Spool.THROTTLE_UNLIMITED and 99 <= loops <= 101  # up to the neutral throttle 0.5
    assert float(spool.throttle_thrust_max) == 1.0
    spool.update(False, F32(0.5))
    assert spool.state is Spool.SHUT_DOWN and spool.outputs_neutral


def _expected_wrench_direction(row) -> np.ndarray:
    """What ArduSub expects of a positive output on a motor with factors `row`: force along
    (forward, lateral, -throttle) (FRD: a positive vertical output pushes down), moments along
    (roll, pitch, yaw)."""
    roll, pitch, yaw, throttle, forward, lateral = row
    return np.array([forward, lateral, -throttle, roll, pitch, yaw], dtype=float)


def test_the_vehicle_files_motor_table_follows_from_both_numberings_geometry():
    vehicle = load_vehicle()
    columns = vehicle.configuration  # rows X Y Z K M N, a column per thruster: the wrench of a positive command
    derived_thruster, derived_direction = [], []
    for row in TABLE:
        expected = _expected_wrench_direction(row)
        used = expected != 0
        matches = [(j + 1, d) for j in range(8) for d in (1, -1)
                   if np.all(np.sign(d * columns[used, j]) == np.sign(expected[used]))]
        assert len(matches) == 1, (row, matches)  # one thruster, one direction per motor
        derived_thruster.append(matches[0][0])
        derived_direction.append(matches[0][1])
    assert vehicle.ardusub.motor_thruster == tuple(derived_thruster)
    assert vehicle.ardusub.motor_direction == tuple(derived_direction)
    # ... and the places agree: ArduSub's 1/5 front right, 2/6 front left, 3/7 rear right, 4/8 rear left.
    # Our verticals' positions from K = y Fz and M = -x Fz; the horizontals' from the yaw moment's sign
    # against the force (45-degree thrusters at (+-a, +-b)).
    quadrant = {(1, 1): "front right", (1, -1): "front left", (-1, 1): "rear right", (-1, -1): "rear left"}
    for n, thruster in enumerate(vehicle.ardusub.motor_thruster, start=1):
        X, Y, Z, K, M, N = columns[:, thruster - 1]
        if Z:
            place = (int(np.sign(-M / Z)), int(np.sign(K / Z)))
        else:  # N = x Fy - y Fx with |x|, |y| the same for all four: the place whose moment has N's sign
            place = next(p for p in quadrant if np.sign(p[0] * Y - p[1] * X) == np.sign(N)
                         and abs(p[0] * Y - p[1] * X) > 1)
        assert quadrant[place] == ["front right", "front left", "rear right", "rear left"][(n - 1) % 4], (n, place)
