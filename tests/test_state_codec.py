"""What crosses the link: float32 quantization and consistently unwrapped Euler angles."""

import math
import warnings

import numpy as np

from sqs_cosim.bridge import messages
from sqs_cosim.bridge.fastpath import Packer, decode_v2
from sqs_cosim.cosim.state_codec import AngleUnwrapper, decode_state, encode_state, quantize_commands, to_float32
from sqs_cosim.vehicle.kinematics import euler_to_quaternion


def test_fields_are_quantized_to_float32_exactly():
    pos = np.array([1.0 / 3.0, -2.718281828, 1e-9])
    nu = np.array([0.1, 0.2, 0.3, -0.4, 0.5, -0.6])
    q = euler_to_quaternion(0.1, -0.2, 0.3)
    message = encode_state(123, pos, q, nu)
    expected = np.concatenate([pos, q, nu]).astype(np.float32).astype(float).tolist()
    assert list(message.values) == expected and all(type(v) is float for v in message.values)
    assert message.position_ned_m == tuple(expected[0:3]) and message.quaternion_wxyz == tuple(expected[3:7])
    assert message.velocity_body_m_s + message.rates_body_rad_s == tuple(expected[7:13])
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


def _float32_cast(values) -> list[float]:
    with warnings.catch_warnings():  # numpy warns on the overflowing cast; its inf is the point
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.asarray(values, dtype=float).astype(np.float32).astype(float).tolist()


def test_rounding_is_a_float32_cast_bit_for_bit_even_beyond_the_range():
    rng = np.random.default_rng(3)
    largest = float(np.finfo(np.float32).max)
    tiny = float(np.finfo(np.float32).smallest_subnormal)
    values = np.concatenate([
        rng.normal(0.0, 1.0, 2000), rng.normal(0.0, 1e30, 200), rng.uniform(-1e-40, 1e-40, 200),
        # halfway between two float32 neighbours: ties to even
        [1.0 + 2.0**-24, 1.0 + 3 * 2.0**-24, -(1.0 + 2.0**-24), tiny / 2, 3 * tiny / 2],
        # at and just beyond the largest float32: rounds down to it, or up to inf
        [largest, largest * (1 + 2.0**-26), -largest * (1 + 2.0**-26), largest * (1 + 2.0**-23), 1e39, -1e300],
        [math.inf, -math.inf, 0.0, -0.0]]).tolist()
    got = to_float32(values)
    want = _float32_cast(values)
    assert [v.hex() for v in got] == [v.hex() for v in want]
    assert to_float32([math.nan])[0] != to_float32([math.nan])[0]  # NaN stays NaN
    assert quantize_commands(np.array(values[:8])).tolist() == want[:8]


def test_a_state_beyond_float32_reaches_the_controllers_non_finite_check():
    """encode_state turns it into inf (as a float32 cast would) instead of raising, and the
    controller side refuses the ODOMETRY that carries it."""
    message = encode_state(10_000, [1e39, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, -1e300, 0.0, 0.0, 0.0, 0.0])
    assert message.values[0] == math.inf and message.values[8] == -math.inf
    as_arrays = encode_state(10_000, np.array([1e39, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0]),
                             np.array([0.0, -1e300, 0.0, 0.0, 0.0, 0.0]))  # what the plant passes
    assert as_arrays == message
    frame = Packer(1, 1).pack(messages.odometry(message))
    received = decode_v2(frame, {messages.ODOMETRY})
    assert received.x == math.inf and messages.state_from_odometry(received) is None
    fine = decode_v2(Packer(1, 1).pack(messages.odometry(encode_state(10_000, [1.0] * 3, [1.0, 0, 0, 0], [0.0] * 6))),
                     {messages.ODOMETRY})
    assert messages.state_from_odometry(fine) == encode_state(10_000, [1.0] * 3, [1.0, 0, 0, 0], [0.0] * 6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing raised nor warned along the way
        eta, nu = decode_state(message, AngleUnwrapper())
    assert eta[0] == math.inf and nu[1] == -math.inf  # in-process: what the controller is given


def test_diagnostics_beyond_float32_arrive_as_non_finite_and_are_refused():
    theta = np.linspace(-1, 1, 18)
    theta[4] = 1e39
    frame = Packer(1, 191).pack(messages.diagnostics(10_000, 2, theta))
    received = decode_v2(frame, {messages.DEBUG_FLOAT_ARRAY})
    assert received.data[5] == math.inf and received.data[1] == np.float32(-1.0)
    assert messages.output_from_diagnostics(received, 18) is None
    theta[4] = 0.25
    output = messages.output_from_diagnostics(
        decode_v2(Packer(1, 191).pack(messages.diagnostics(10_000, 2, theta)), {messages.DEBUG_FLOAT_ARRAY}), 18)
    assert output.n_saturated == 2 and output.theta_hat.tolist() == _float32_cast(theta)
