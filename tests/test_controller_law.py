"""The online law (Eqs. 20, 24, 32, 40, 42, 44), actuation, and the controller object."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sqs_cosim.controller.config import ControllerConfig
from sqs_cosim.controller.controller import SqsAdaptiveController, build_controller
from sqs_cosim.controller.design import design_controller
from sqs_cosim.controller.law import (
    LawSettings,
    LawState,
    actuate,
    adaptation_update,
    law_step,
    nominal_and_feedforward,
    tracking_errors,
)
from sqs_cosim.controller.model import NominalModel, unforced_acceleration
from sqs_cosim.controller.regressor import regressor, theta_error
from sqs_cosim.errors import ConfigError
from sqs_cosim.trajectory import Helix
from sqs_cosim.vehicle import dynamics
from sqs_cosim.vehicle.kinematics import jacobian, jacobian_derivative, jacobian_inverse, wrap_angle
from sqs_cosim.vehicle.params import load_vehicle
from sqs_cosim.vehicle.thrusters import allocation_matrix, configuration_matrix, installed_mask

SPACING_S = 5.0  # our choice of nominal-point spacing
DT_S = 0.01


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def helix():
    return Helix(5.0, 0.05, 0.05)


@pytest.fixture(scope="module")
def nominal(vehicle):
    return vehicle.scaled(0.5, 0.5)


@pytest.fixture(scope="module")
def design(helix, nominal):
    return design_controller(helix, nominal, 60.0, SPACING_S)


def on_reference(helix, t):
    eta, eta_dot, _ = helix.evaluate(t)
    return eta, jacobian_inverse(eta) @ eta_dot


def test_angle_errors_are_wrapped():
    eta_r = np.array([0, 0, 0, 0.0, 0.0, 7.0])  # unwrapped helix heading
    eta = np.array([0, 0, 0, 0.0, 0.0, float(wrap_angle(7.0)) - 0.01])  # a vehicle's heading
    e, e_dot = tracking_errors(eta_r, np.zeros(6), eta, np.zeros(6))
    assert e[5] == pytest.approx(0.01, abs=1e-12)
    e, _ = tracking_errors(np.array([0, 0, 0, 3.1, 0, -3.1]), np.zeros(6),
                           np.array([0, 0, 0, -3.1, 0, 3.1]), np.zeros(6))
    np.testing.assert_allclose(e[3:], [6.2 - 2 * math.pi, 0, 2 * math.pi - 6.2], atol=1e-12)


def test_feedforward_is_zero_at_nominal_points_and_second_order_between(helix, nominal, design):
    model = NominalModel.from_params(nominal)

    def exact_tau_r(t):
        eta, eta_dot, eta_ddot = helix.evaluate(t)
        return eta_ddot - unforced_acceleration(model, np.concatenate([eta, eta_dot]))

    i = 3
    t_i = design.t_nominal_s[i]
    tau_r, tau_ff = nominal_and_feedforward(design, i, *helix.evaluate(t_i))
    np.testing.assert_allclose(tau_ff, 0.0, atol=1e-15)
    errors, zeroths = [], []
    for dt in (0.25, 0.5, 1.0):
        tau_r, tau_ff = nominal_and_feedforward(design, i, *helix.evaluate(t_i + dt))
        zeroth = np.abs(tau_r - exact_tau_r(t_i + dt)).max()
        first = np.abs(tau_r + tau_ff - exact_tau_r(t_i + dt)).max()
        assert first < 0.2 * zeroth
        errors.append(first)
        zeroths.append(zeroth)
    # Without tau_ff the error is first order in t - t_i; Eq. 24 leaves a second-order one.
    assert zeroths[1] / zeroths[0] == pytest.approx(2.0, rel=0.1)
    # Second order: doubling the distance from t_i quadruples the residual.
    assert errors[1] / errors[0] == pytest.approx(4.0, rel=0.1)
    assert errors[2] / errors[1] == pytest.approx(4.0, rel=0.1)


def test_on_reference_the_law_is_the_nominal_input(helix, nominal, design):
    model = NominalModel.from_params(nominal)
    settings = LawSettings(gamma=design.gamma, adaptation_gain=2e3, dt_s=DT_S)
    t = design.t_nominal_s[2]
    eta, nu = on_reference(helix, t)
    terms, state = law_step(t, eta, nu, LawState.initial(), design, model, helix, settings)
    np.testing.assert_allclose(terms.eta_err, 0.0, atol=1e-12)
    np.testing.assert_allclose(terms.eta_dot_err, 0.0, atol=1e-12)
    np.testing.assert_allclose(terms.tau_fb, 0.0, atol=1e-10)
    np.testing.assert_array_equal(terms.tau_r, design.tau_r[2])
    np.testing.assert_allclose(terms.tau_breve, design.tau_r[2], atol=1e-10)
    np.testing.assert_allclose(state.theta_hat, 0.0, atol=1e-10)  # no error, no adaptation
    assert terms.v1 == pytest.approx(0.0, abs=1e-20)
    # The nominal vehicle under this wrench follows the reference acceleration (Eq. 20).
    tau_body = model.mass @ (jacobian_inverse(eta) @ terms.tau_breve)
    nu_dot = dynamics.body_acceleration(nominal, eta, nu, tau_body)
    eta_ddot = jacobian(eta) @ nu_dot + jacobian_derivative(eta, nu) @ nu
    np.testing.assert_allclose(eta_ddot, helix.eta_ddot(t), atol=1e-10)


def test_adaptive_term_with_the_true_theta_cancels_the_model_error(vehicle, helix, nominal, design):
    """Sign check of Eq. 44: Theta_hat = true - nominal makes the TRUE vehicle follow the
    reference acceleration; Theta_hat = 0 does not."""
    model = NominalModel.from_params(nominal)
    settings = LawSettings(gamma=design.gamma, adaptation_gain=0.0, dt_s=DT_S)
    theta = theta_error(vehicle, nominal)
    for t in (design.t_nominal_s[1], design.t_nominal_s[1] + 2.3):
        eta, nu = on_reference(helix, t)
        for theta_hat, should_match in ((theta, True), (np.zeros(18), False)):
            terms, _ = law_step(t, eta, nu, LawState.initial(theta_hat), design, model, helix, settings)
            tau_body = model.mass @ (jacobian_inverse(eta) @ terms.tau_breve)
            nu_dot = dynamics.body_acceleration(vehicle, eta, nu, tau_body)
            eta_ddot = jacobian(eta) @ nu_dot + jacobian_derivative(eta, nu) @ nu
            # Off the nominal point, Eq. 24 is first order; the residual is its O(dt^2) part.
            tol = 1e-9 if t == design.t_nominal_s[1] else 2e-3
            gap = np.abs(eta_ddot - helix.eta_ddot(t)).max()
            if should_match:
                assert gap < tol
            else:
                assert gap > 0.02


def test_adaptation_update_direction_and_purity(helix, nominal, design):
    model = NominalModel.from_params(nominal)
    gain = np.linspace(100.0, 1800.0, 18)
    settings = LawSettings(gamma=design.gamma, adaptation_gain=gain, dt_s=DT_S)
    t = 7.0
    eta, nu = on_reference(helix, t)
    eta = eta + np.array([0.02, -0.01, 0.03, 0.0, 0.0, 0.01])
    nu = nu + 0.01
    state = LawState.initial(np.full(18, 0.5))
    before = state.theta_hat.copy()
    terms, new = law_step(t, eta, nu, state, design, model, helix, settings)
    np.testing.assert_array_equal(state.theta_hat, before)  # input state untouched
    # Eq. 42 by explicit Euler: Theta_hat + dt Gamma Y^T (eta_err + eta_dot_err).
    J = jacobian(eta)
    nu_dot_ref = jacobian_inverse(eta) @ (helix.eta_ddot(t) - jacobian_derivative(eta, nu) @ nu)
    Y = J @ model.mass_inv @ regressor(nu, nu_dot_ref)
    s = terms.eta_err + terms.eta_dot_err
    np.testing.assert_allclose(new.theta_hat, before + DT_S * gain * (Y.T @ s), rtol=1e-12)
    np.testing.assert_allclose(adaptation_update(before, Y, s, gain, DT_S), new.theta_hat, rtol=1e-12)
    np.testing.assert_allclose(terms.tau_theta, Y @ before, rtol=1e-12)
    np.testing.assert_allclose(terms.tau_fb, 0.5 * design.gamma * s, rtol=1e-12)
    xi_err = np.concatenate([terms.eta_err, terms.eta_dot_err])
    assert terms.v1 == pytest.approx(xi_err @ design.W_inv @ xi_err)


def test_measured_acceleration_option_uses_the_last_nu(helix, nominal, design):
    model = NominalModel.from_params(nominal)
    settings = LawSettings(gamma=design.gamma, adaptation_gain=0.0, dt_s=DT_S,
                           acceleration_source="measured")
    eta, nu = on_reference(helix, 3.0)
    theta_hat = np.ones(18)
    state = LawState(theta_hat=theta_hat, nu_prev=nu - 0.001)
    terms, new = law_step(3.0, eta, nu, state, design, model, helix, settings)
    Y = jacobian(eta) @ model.mass_inv @ regressor(nu, np.full(6, 0.1))
    np.testing.assert_allclose(terms.tau_theta, Y @ theta_hat, rtol=1e-9)
    np.testing.assert_array_equal(new.nu_prev, nu)
    with pytest.raises(ConfigError, match="acceleration_source"):
        LawSettings(gamma=1.0, adaptation_gain=0.0, dt_s=DT_S, acceleration_source="imu")
    with pytest.raises(ConfigError, match="adaptation_gain"):
        LawSettings(gamma=1.0, adaptation_gain=-1.0, dt_s=DT_S)


@pytest.mark.parametrize("layout", ["six", "heavy8"])
def test_actuation_delivers_the_wrench_unless_saturated(vehicle, nominal, layout):
    model = NominalModel.from_params(nominal)
    T = configuration_matrix(vehicle, layout)
    mask = installed_mask(vehicle, layout)
    alloc = allocation_matrix(vehicle, layout)
    eta = np.array([1.0, 2.0, 3.0, 0.1, -0.2, 2.5])
    tau_breve = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    act = actuate(model, vehicle, eta, tau_breve, alloc, mask)
    np.testing.assert_allclose(act.tau_body, model.mass @ jacobian_inverse(eta) @ tau_breve)
    assert act.commands.shape == (8,) and act.n_saturated == 0
    assert np.all(act.commands[~mask] == 0.0) and np.all(act.thrust_n[~mask] == 0.0)
    np.testing.assert_allclose(T @ act.thrust_n[mask], act.tau_body, atol=1e-10)
    big = actuate(model, vehicle, eta, 100.0 * tau_breve, alloc, mask)
    assert big.n_saturated > 0 and np.abs(big.commands).max() == 1.0


def test_controller_is_deterministic_and_checks_its_inputs(vehicle, helix, nominal, design):
    a = SqsAdaptiveController(design, nominal, layout="six", adaptation_gain=2e3, dt_s=DT_S)
    b = SqsAdaptiveController(design, nominal, layout="six", adaptation_gain=2e3, dt_s=DT_S,
                              trajectory=Helix(5.0, 0.05, 0.05))
    rng = np.random.default_rng(2)
    for k in range(20):
        t = k * DT_S
        eta, nu = on_reference(helix, t)
        eta = eta + rng.normal(scale=0.01, size=6)
        oa, ob = a.step(t, eta, nu), b.step(t, eta, nu)
        for field in dataclasses.fields(oa):
            va, vb = getattr(oa, field.name), getattr(ob, field.name)
            assert np.array_equal(va, vb), field.name
    assert oa.commands.shape == (8,) and oa.thrust_n.shape == (8,) and oa.theta_hat.shape == (18,)
    assert not np.array_equal(a.theta_hat, np.zeros(18))
    a.reset()
    np.testing.assert_array_equal(a.theta_hat, np.zeros(18))
    with pytest.raises(ConfigError, match="nominal model"):
        SqsAdaptiveController(design, vehicle)
    with pytest.raises(ConfigError, match="trajectory"):
        SqsAdaptiveController(design, nominal, trajectory=Helix(4.0, 0.05, 0.05))
    with pytest.raises(ConfigError, match="layout"):
        SqsAdaptiveController(design, nominal, layout="quad")


def test_wrapped_and_unwrapped_heading_give_the_same_commands(helix, nominal, design):
    a = SqsAdaptiveController(design, nominal, layout="six", adaptation_gain=2e3)
    b = SqsAdaptiveController(design, nominal, layout="six", adaptation_gain=2e3)
    t = 52.0  # psi_r = pi/2 + 2.6 > pi
    eta, nu = on_reference(helix, t)
    eta = eta + np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.02])
    wrapped = eta.copy()
    wrapped[5] = float(wrap_angle(eta[5]))
    assert wrapped[5] != eta[5]
    np.testing.assert_allclose(a.step(t, eta, nu).commands, b.step(t, wrapped, nu).commands, atol=1e-12)


def test_adaptation_freezes_while_saturated(helix, nominal, design):
    far = np.array([3.0, 3.0, 3.0, 0.0, 0.0, 0.0])
    eta, nu = on_reference(helix, 1.0)
    frozen = SqsAdaptiveController(design, nominal, layout="six", adaptation_gain=2e3)
    free = SqsAdaptiveController(design, nominal, layout="six", adaptation_gain=2e3,
                                 freeze_adaptation_on_saturation=False)
    out = frozen.step(1.0, eta + far, nu)
    free.step(1.0, eta + far, nu)
    assert out.saturated
    np.testing.assert_array_equal(frozen.theta_hat, np.zeros(18))
    assert np.abs(free.theta_hat).max() > 0.0


def test_build_controller_from_config(vehicle, helix):
    config = ControllerConfig(adaptation_gain=5e3, layout="six", spacing_s=10.0)
    ctrl = build_controller(config, vehicle, helix, duration_s=40.0)
    assert ctrl.design.n_points == 5
    assert ctrl.design.matches(vehicle.scaled(0.5, 0.5))
    np.testing.assert_array_equal(ctrl.settings.adaptation_gain, np.full(18, 5e3))
    eta, nu = on_reference(helix, 0.0)
    out = ctrl.step(0.0, eta, nu)
    assert out.interval == 0 and not out.saturated
