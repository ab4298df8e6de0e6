"""The Python vehicle model against closed forms and invariants (Fossen 2011)."""

import math

import numpy as np
import pytest

from sqs_cosim.errors import SingularityError
from sqs_cosim.vehicle import dynamics, kinematics, thrusters
from sqs_cosim.vehicle.vehicle_file import load_vehicle

RNG = np.random.default_rng(20080301)
P = load_vehicle()


def random_eta() -> np.ndarray:
    return np.concatenate([RNG.uniform(-10, 10, 3), RNG.uniform(-1.2, 1.2, 3)])


def test_mass_matrix_symmetric_positive_definite():
    M = dynamics.mass_matrix(P)
    np.testing.assert_array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0.0
    # Diagonal: rigid body plus the (sign-flipped) added-mass derivatives.
    np.testing.assert_allclose(np.diag(M), [17.0, 24.2, 26.07, 0.28, 0.28, 0.28])


@pytest.mark.parametrize("trial", range(20))
def test_coriolis_is_skew_symmetric(trial):
    nu = RNG.normal(size=6)
    for M in (dynamics.rigid_body_mass(P), dynamics.added_mass(P)):
        C = dynamics.coriolis_from_mass(M, nu)
        np.testing.assert_allclose(C, -C.T, atol=1e-15)
        # Skew-symmetry means Coriolis forces do no work.
        assert abs(nu @ C @ nu) < 1e-12


def test_damping_is_dissipative_and_matches_its_entries():
    nu = np.array([0.3, -0.2, 0.1, 0.05, -0.04, 0.02])
    D = dynamics.damping(P, nu)
    np.testing.assert_allclose(np.diag(D), -P.linear_damping - P.quadratic_damping * np.abs(nu))
    assert nu @ D @ nu > 0.0


@pytest.mark.parametrize("trial", range(10))
def test_jacobian_inverse_and_derivative(trial):
    eta, nu = random_eta(), RNG.normal(size=6)
    J = kinematics.jacobian(eta)
    np.testing.assert_allclose(J @ kinematics.jacobian_inverse(eta), np.eye(6), atol=1e-12)
    # dJ/dt along eta_dot = J nu, against a central difference.
    h = 1e-6
    eta_dot = J @ nu
    numeric = (kinematics.jacobian(eta + h * eta_dot) - kinematics.jacobian(eta - h * eta_dot)) / (2 * h)
    np.testing.assert_allclose(kinematics.jacobian_derivative(eta, nu), numeric, atol=1e-7)


def test_rotation_is_orthonormal_and_quaternion_round_trips():
    for _ in range(20):
        phi, theta, psi = RNG.uniform(-3, 3), RNG.uniform(-1.5, 1.5), RNG.uniform(-3, 3)
        R = kinematics.rotation_body_to_ned(phi, theta, psi)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        q = kinematics.euler_to_quaternion(phi, theta, psi)
        assert q[0] >= 0.0 and abs(np.linalg.norm(q) - 1.0) < 1e-14
        # The quaternion's rotation matrix equals R (Fossen Eq. 2.72).
        w, x, y, z = q
        Rq = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        np.testing.assert_allclose(Rq, R, atol=1e-14)
        back = kinematics.quaternion_to_euler(q)
        np.testing.assert_allclose(kinematics.wrap_angle(back - [phi, theta, psi]), 0.0, atol=1e-12)


def test_wrap_angle_gives_smallest_signed_angle():
    assert kinematics.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert kinematics.wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    assert kinematics.wrap_angle(2 * math.pi * 7 + 0.1) == pytest.approx(0.1)
    assert isinstance(kinematics.wrap_angle(0.5), float)


def test_wrap_angle_of_a_float_is_the_array_result_bit_for_bit():
    angles = np.concatenate([np.random.default_rng(3).uniform(-60.0, 60.0, 20_000),
                             [math.pi, -math.pi, 3 * math.pi, 0.0, -0.0, 1e-300, -1e-300, 1e10]])
    one_by_one = np.array([kinematics.wrap_angle(float(angle)) for angle in angles])
    assert np.array_equal(one_by_one.view(np.int64), kinematics.wrap_angle(angles).view(np.int64))


def test_euler_singularity_is_refused_with_a_message():
    with pytest.raises(SingularityError, match="pitch theta = 90.000 deg is within 0.1 deg of \\+-90 deg"):
        kinematics.jacobian(np.array([0, 0, 0, 0, math.pi / 2, 0]))
    with pytest.raises(SingularityError):
        kinematics.jacobian_inverse(np.array([0, 0, 0, 0.3, -math.pi / 2 + 1e-4, 0]))
    kinematics.jacobian(np.array([0, 0, 0, 0, math.radians(89.8), 0]))  # outside the margin: fine


@pytest.mark.parametrize("trial", range(10))
def test_restoring_force_is_the_gradient_of_the_potential(trial):
    eta = random_eta()
    h = 1e-6
    grad = np.array(
        [
            (dynamics.potential_energy(P, eta + h * e) - dynamics.potential_energy(P, eta - h * e)) / (2 * h)
            for e in np.eye(6)
        ]
    )
    # g(eta) = J^T dU/deta (generalized forces in the body frame).
    np.testing.assert_allclose(dynamics.restoring(P, eta), kinematics.jacobian(eta).T @ grad, atol=1e-7)


def test_restoring_closed_form_at_level_attitude():
    g = dynamics.restoring(P, np.zeros(6))
    # Net buoyancy of 2 N pushes up (negative z in NED); no moments when level.
    np.testing.assert_allclose(g, [0, 0, P.buoyancy_n - P.weight_n, 0, 0, 0], atol=1e-15)
    g = dynamics.restoring(P, np.array([0, 0, 0, 0.1, 0, 0]))
    # Roll restoring moment z_g W sin(phi) (Fossen Eq. 4.6 with r_b = 0).
    assert g[3] == pytest.approx(0.02 * P.weight_n * math.sin(0.1))


def test_current_with_matching_velocity_leaves_only_restoring_forces():
    # A vehicle drifting with the current feels no damping or added-mass Coriolis force.
    eta = np.array([0, 0, 5, 0.1, -0.2, 1.0])
    current = np.array([0.4, -0.3, 0.1])
    nu = dynamics.current_in_body(eta, current)
    n = dynamics.hydro_forces(P, eta, nu, current)
    expected = dynamics.coriolis_from_mass(dynamics.rigid_body_mass(P), nu) @ nu + dynamics.restoring(P, eta)
    np.testing.assert_allclose(n, expected, atol=1e-12)


def test_thrust_curve_and_inverse():
    cmd = np.linspace(-1, 1, 41)
    thrust = thrusters.thrust_from_command(P, cmd)
    np.testing.assert_allclose(thrust, 40.0 * cmd * np.abs(cmd))
    np.testing.assert_allclose(thrusters.command_from_thrust(P, thrust), cmd, atol=1e-15)
    np.testing.assert_array_equal(thrusters.thrust_from_command(P, np.array([1.7, -3.0])), [40.0, -40.0])


@pytest.mark.parametrize("layout, count", [("heavy8", 8), ("six", 6)])
def test_allocation_reproduces_any_wrench(layout, count):
    T = thrusters.configuration_matrix(P, layout)
    A = thrusters.allocation_matrix(P, layout)
    assert T.shape == (6, count) and A.shape == (count, 6)
    for _ in range(10):
        tau = RNG.normal(size=6)
        np.testing.assert_allclose(T @ (A @ tau), tau, atol=1e-12)
    if count == 8:
        # Minimum norm: the thrusts lie in the row space of T.
        f = A @ RNG.normal(size=6)
        null = np.linalg.svd(T)[2][6:]
        np.testing.assert_allclose(null @ f, 0.0, atol=1e-12)
    np.testing.assert_array_equal(thrusters.installed_mask(P, layout).sum(), count)
