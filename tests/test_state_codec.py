"""What crosses the link: float32 quantization and consistently unwrapped Euler angles."""

import math

import numpy as np

from bridge.state_codec import AngleUnwrapper, decode_state, encode_state, quantize_commands
from sqs_cosim.vehicle.kinematics import euler_to_quaternion


def test_fields_are_quantized_to_float32_exactly():
    pos = np.array([1.0 / 3.0, -2.718281828, 1e-9])
    nu = np.array([0.1, 0.2, 0.3, -0.4, 0.5, -0.6])
    q = euler_to_quaternion(0.1, -0.2, 0.3)
    message = encode_state(123, pos, q, nu)
    assert message.position_ned_m.dtype == np.float32 and message.quaternion_wxyz.dtype == np.float32
    eta, nu_out = decode_state(message, AngleUnwrapper())
    np.testing.assert_array_equal(eta[:3], pos.astype(np.float32).astype(float))
    np.testing.assert_array_equal(nu_out, nu.astype(np.float32).astype(float))
    np.testing.assert_allclose(eta[3:], [0.1, -0.2, 0.3], atol=1e-6)  # float32 attitude
    assert message.time_usec == 123


def test_yaw_stays_continuous_across_the_quaternion_cut():
    unwrapper = AngleUnwrapper()
    psis = np.linspace(2.5, 4 * math.pi + 1.0, 400)  # more than two full turns, like the helix
    decoded = [decode_state(encode_state(0, np.zeros(3), euler_to_quaternion(0.05, 0.02, psi), np.zeros(6)),
                            unwrapper)[0][5] for psi in psis]
    np.testing.assert_allclose(decoded, psis, atol=1e-6)


def test_first_angles_pass_through_wrapped():
    unwrapper = AngleUnwrapper()
    eta, _ = decode_state(encode_state(0, np.zeros(3), euler_to_quaternion(0.0, 0.0, 3 * math.pi / 2), np.zeros(6)),
                          unwrapper)
    assert eta[5] == np.float64(eta[5]) and abs(eta[5] + math.pi / 2) < 1e-6


def test_commands_are_quantized_like_hil_actuator_controls():
    commands = np.array([0.1, -1.0 / 3.0, 1.0, 0.0, 0.7, -0.25, 0.123456789, 1e-12])
    out = quantize_commands(commands)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, commands.astype(np.float32).astype(float))
