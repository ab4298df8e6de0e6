"""The online law (Eqs. 20, 24, 32, 40, 42, 44), actuation, and the controller object."""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle

import numpy as np
import pytest
from paper_law import paper_settings

from sqs_cosim.controller.adaptive_controller import SqsAdaptiveController
from sqs_cosim.controller.config import ControllerConfig
from sqs_cosim.controller.law import (
    LawState,
    actuate,
    adaptation_update,
    law_step,
    nominal_and_feedforward,
    project_theta,
    tracking_errors,
)
from sqs_cosim.controller.model import NominalModel, unforced_acceleration
from sqs_cosim.controller.offline_design import design_controller
from sqs_cosim.controller.regressor import regressor, theta_box, theta_error
from sqs_cosim.errors import ConfigError, SingularityError
from sqs_cosim.trajectory import Helix
from sqs_cosim.vehicle import dynamics
from sqs_cosim.vehicle.kinematics import jacobian, jacobian_derivative, jacobian_inverse, wrap_angle
from sqs_cosim.vehicle.thrusters import allocation_matrix, configuration_matrix, installed_mask

SPACING_S = 5.0  # our choice of nominal-point spacing
DT_S = 0.01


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
    settings = paper_settings(design, nominal, adaptation_gain=2e3, dt_s=DT_S)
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
    settings = paper_settings(design, nominal, adaptation_gain=0.0, dt_s=DT_S)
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
    settings = paper_settings(design, nominal, adaptation_gain=gain, dt_s=DT_S)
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
    settings = paper_settings(design, nominal, adaptation_gain=0.0, dt_s=DT_S,
                              acceleration_source="measured")
    eta, nu = on_reference(helix, 3.0)
    theta_hat = np.ones(18)
    state = LawState(theta_hat=theta_hat, nu_prev=nu - 0.001)
    terms, new = law_step(3.0, eta, nu, state, design, model, helix, settings)
    Y = jacobian(eta) @ model.mass_inv @ regressor(nu, np.full(6, 0.1))
    np.testing.assert_allclose(terms.tau_theta, Y @ theta_hat, rtol=1e-9)
    np.testing.assert_array_equal(new.nu_prev, nu)
    with pytest.raises(ConfigError, match="acceleration_source"):
        ControllerConfig(acceleration_source="imu")
    with pytest.raises(ConfigError, match="adaptation_gain"):
        ControllerConfig(adaptation_gain=-1.0)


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
    config = ControllerConfig(layout="six", adaptation_gain=2e3, dt_s=DT_S)
    a = SqsAdaptiveController(design, nominal, config)
    b = SqsAdaptiveController(design, nominal, config, trajectory=Helix(5.0, 0.05, 0.05))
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
    for copied in (copy.copy(oa), copy.deepcopy(oa), pickle.loads(pickle.dumps(oa))):  # views made when read
        for field in dataclasses.fields(oa):
            assert np.array_equal(getattr(copied, field.name), getattr(oa, field.name)), field.name
    assert not np.array_equal(a.theta_hat, np.zeros(18))
    a.reset()
    np.testing.assert_array_equal(a.theta_hat, np.zeros(18))
    with pytest.raises(ConfigError, match="nominal model"):
        SqsAdaptiveController(design, vehicle, config)
    with pytest.raises(ConfigError, match="trajectory"):
        SqsAdaptiveController(design, nominal, config, trajectory=Helix(4.0, 0.05, 0.05))
    with pytest.raises(ConfigError, match="layout"):
        SqsAdaptiveController(design, nominal, ControllerConfig(layout="quad"))


def test_wrapped_and_unwrapped_heading_give_the_same_commands(helix, nominal, design):
    a = SqsAdaptiveController(design, nominal, ControllerConfig(layout="six", adaptation_gain=2e3))
    b = SqsAdaptiveController(design, nominal, ControllerConfig(layout="six", adaptation_gain=2e3))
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
    frozen = SqsAdaptiveController(design, nominal, ControllerConfig(layout="six", adaptation_gain=2e3))
    free = SqsAdaptiveController(design, nominal, ControllerConfig(layout="six", adaptation_gain=2e3,
                                                                   freeze_adaptation_on_saturation=False))
    out = frozen.step(1.0, eta + far, nu)
    free.step(1.0, eta + far, nu)
    assert out.saturated
    np.testing.assert_array_equal(frozen.theta_hat, np.zeros(18))
    assert np.abs(free.theta_hat).max() > 0.0


def test_the_controller_takes_every_setting_from_its_config(vehicle, helix):
    """The defaults of ControllerConfig are the controller's: Gamma, the box of c = 50, the
    freeze, the normalized update with e-modification, no disturbance estimate."""
    config = ControllerConfig(adaptation_gain=5e3, layout="six", spacing_s=10.0)
    nominal = vehicle.scaled(0.5, 0.5)
    design = design_controller(helix, nominal, 40.0, config)
    ctrl = SqsAdaptiveController(design, nominal, config, helix)
    assert ctrl.design.n_points == 5 and ctrl.config is config
    np.testing.assert_array_equal(ctrl.settings.adaptation_gain, np.full(18, 5e3))
    eta, nu = on_reference(helix, 0.0)
    out = ctrl.step(0.0, eta, nu)
    assert out.interval == 0 and not out.saturated
    lower, upper = ctrl.theta_box
    p0 = np.concatenate([nominal.added_mass, nominal.linear_damping, nominal.quadratic_damping])
    np.testing.assert_array_equal(upper, -p0)  # theta_bound_factor 50: [49 p0, -p0]
    np.testing.assert_allclose(lower, 49.0 * p0, rtol=1e-15)
    assert ctrl.settings.update == "normalized" and ctrl.settings.e_modification == 1e-4
    assert ctrl.disturbance_hat is None and ctrl.settings.disturbance_gain is None
    assert ctrl.beyond_paper == config.beyond_paper()
    other = SqsAdaptiveController(
        design, nominal, ControllerConfig(layout="six", theta_bound_factor=float("inf"),
                                          freeze_adaptation_on_saturation=False), helix)
    assert other.theta_box is None and "freeze on saturation" not in other.beyond_paper
    again = SqsAdaptiveController(design, nominal, ControllerConfig(layout="six", theta_bound_factor=2.0), helix)
    np.testing.assert_array_equal(again.theta_box[0], p0)
    assert again.settings.adaptation_gain[0] == 2000.0
    with pytest.raises(TypeError, match="ControllerConfig"):
        SqsAdaptiveController(design, nominal, "six")


# --- parameter projection ------------------------------------------------------------------

def test_theta_box_is_the_physical_prior(vehicle, nominal):
    """True derivative between 0 and c x nominal (same sign, at most c times the magnitude):
    Theta = true - nominal in [-p0, (c - 1) p0] for the negative p0 of Fossen's signs."""
    lower, upper = theta_box(nominal, 3.0)
    p0 = np.concatenate([nominal.added_mass, nominal.linear_damping, nominal.quadratic_damping])
    assert np.all(p0 < 0.0)
    np.testing.assert_allclose(lower, 2.0 * p0)
    np.testing.assert_allclose(upper, -p0)
    assert lower[11] == pytest.approx(-0.07) and upper[11] == pytest.approx(0.035)  # N_r
    theta = theta_error(vehicle, nominal)  # the 50 % model: true = 2 x nominal, inside
    assert np.all(lower <= theta) and np.all(theta <= upper)
    assert np.all(lower <= 0.0) and np.all(0.0 <= upper)  # the nominal model is inside
    lower1, upper1 = theta_box(nominal, 1.0)  # c = 1: |true| <= |nominal|
    np.testing.assert_array_equal(lower1, 0.0)
    np.testing.assert_allclose(upper1, -p0)
    # A zero nominal derivative pins its Theta to 0; a positive one flips the box.
    other = dataclasses.replace(nominal, added_mass=np.array([0.0, 1.0, -1.0, -1.0, -1.0, -1.0]))
    lo, hi = theta_box(other, 3.0)
    assert (lo[0], hi[0]) == (0.0, 0.0) and (lo[1], hi[1]) == (-1.0, 2.0)
    for bad in (0.5, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            theta_box(nominal, bad)


def test_projection_clips_a_component_beyond_its_bound_and_leaves_the_others():
    lower = np.full(18, -1.0)
    upper = np.full(18, 2.0)
    theta = np.linspace(-0.9, 1.9, 18)  # all inside
    theta[3], theta[7], theta[12] = 5.0, -3.0, 2.0  # above, below, on the bound
    projected = project_theta(theta, lower, upper)
    assert projected[3] == 2.0 and projected[7] == -1.0 and projected[12] == 2.0
    inside = np.ones(18, dtype=bool)
    inside[[3, 7]] = False
    np.testing.assert_array_equal(projected[inside], theta[inside])  # bit for bit
    np.testing.assert_array_equal(project_theta(theta, None, None), theta)  # no box
    assert project_theta(theta, None, None) is not theta


def test_law_step_projects_the_update(helix, nominal, design):
    """A big error pushes Theta_hat out of the box: the law clips exactly those components."""
    model = NominalModel.from_params(nominal)
    lower, upper = theta_box(nominal, 3.0)
    free = paper_settings(design, nominal, adaptation_gain=2e5, dt_s=DT_S)
    boxed = paper_settings(design, nominal, adaptation_gain=2e5, dt_s=DT_S, theta_bound_factor=3.0)
    np.testing.assert_array_equal(boxed.theta_lower, lower)
    t = 7.0
    eta, nu = on_reference(helix, t)
    eta = eta + np.array([0.3, -0.2, 0.3, 0.05, -0.05, 0.1])
    nu = nu + np.array([0.2, -0.1, 0.1, 0.2, -0.2, 0.3])
    _, unprojected = law_step(t, eta, nu, LawState.initial(), design, model, helix, free)
    terms, projected = law_step(t, eta, nu, LawState.initial(), design, model, helix, boxed)
    out = (unprojected.theta_hat < lower) | (unprojected.theta_hat > upper)
    assert out.any() and not out.all()
    np.testing.assert_array_equal(projected.theta_hat,
                                  np.clip(unprojected.theta_hat, lower, upper))
    np.testing.assert_array_equal(projected.theta_hat[~out], unprojected.theta_hat[~out])


def test_controller_projection_options(helix, nominal, design):
    far = np.array([3.0, 3.0, 3.0, 0.3, 0.3, 0.3])
    eta, nu = on_reference(helix, 1.0)
    nu = nu + 0.5
    def config(bound: float) -> ControllerConfig:
        return ControllerConfig(layout="six", adaptation_gain=1e6, freeze_adaptation_on_saturation=False,
                                theta_bound_factor=bound)

    boxed = SqsAdaptiveController(design, nominal, config(3.0))
    free = SqsAdaptiveController(design, nominal, config(math.inf))
    assert free.theta_box is None
    lower, upper = boxed.theta_box
    np.testing.assert_array_equal(lower, theta_box(nominal, 3.0)[0])
    for _ in range(3):
        boxed.step(1.0, eta + far, nu)
        free.step(1.0, eta + far, nu)
    assert np.any(free.theta_hat < lower) or np.any(free.theta_hat > upper)
    assert np.all(lower <= boxed.theta_hat) and np.all(boxed.theta_hat <= upper)
    with pytest.raises(ConfigError, match="theta_bound_factor"):
        ControllerConfig(theta_bound_factor=0.5)
    with pytest.raises(ConfigError, match="theta_hat0"):
        SqsAdaptiveController(design, nominal, ControllerConfig(), theta_hat0=np.full(18, 100.0))


# --- the fast step ---------------------------------------------------------------------------

def _close_health(health: dict, ref) -> bool:
    """The two records of `adaptation_summary` agree to rounding (the counts exactly)."""
    other = ref.adaptation_summary()["adaptation"]
    for key, value in health.items():
        if isinstance(value, float):
            assert value == pytest.approx(other[key], rel=1e-9, abs=1e-15), key
        elif key == "disturbance_hat_final" and value is not None:
            np.testing.assert_allclose(value, other[key], rtol=1e-12, atol=1e-13)
        else:
            assert value == other[key], key
    return True


def _assert_outputs_close(fast, ref, rtol=1e-12):
    for field in dataclasses.fields(fast):
        a, b = getattr(fast, field.name), getattr(ref, field.name)
        if field.name in ("interval", "n_saturated", "t_s", "n_at_bound"):
            assert a == b, field.name
            continue
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        assert a.shape == b.shape, field.name
        if field.name == "commands":
            # command = sign(F) sqrt(|F| / F_max) is ill-conditioned near F = 0: compare the
            # thrusts they stand for, F / F_max = command |command|, instead.
            a, b = a * np.abs(a), b * np.abs(b)
        scale = max(float(np.abs(b).max()), 1e-300)  # relative to the vector's size
        assert float(np.abs(a - b).max()) <= rtol * scale, field.name


@pytest.mark.parametrize(
    "layout, source, freeze, bound, update, e_mod, disturbance, restoring, regressor_state",
    [("six", "reference", True, 3.0, "euler", 0.0, False, False, "measured"),
     ("six", "measured", False, None, "normalized", 3e-4, False, True, "measured"),
     ("heavy8", "reference", False, 3.0, "normalized", 1e-2, True, True, "measured"),
     ("heavy8", "measured", True, 2.5, "euler", 3e-4, True, False, "measured"),
     ("six", "reference", False, None, "normalized", 0.0, True, False, "measured"),
     ("heavy8", "reference", True, 3.0, "normalized", 1e-4, False, True, "measured"),
     ("heavy8", "reference", True, 3.0, "normalized", 1e-4, True, True, "reference"),
     ("six", "reference", False, None, "euler", 0.0, False, True, "reference")],
)
def test_fast_step_equals_the_pure_law(vehicle, nominal, layout, source, freeze, bound, update, e_mod,
                                       disturbance, restoring, regressor_state):
    """`step` (plain floats) against `step_reference` (law_step + actuate) from the same state,
    over random states near and far from a helix and a lawnmower (some saturating), for each
    update, with and without e-modification, projection, the restoring parameter, the
    disturbance estimate and the regressor on the reference: the outputs, the estimates and the excitation sums agree. The
    nominal vehicle's centre of buoyancy is moved off the CO, so the moment rows of the
    restoring column count."""
    from sqs_cosim.trajectory import Lawnmower

    rng = np.random.default_rng(11)
    gain = np.linspace(500.0, 5000.0, 18)
    nominal = dataclasses.replace(nominal, r_b_m=np.array([0.01, -0.02, -0.03]))
    for trajectory in (Helix(5.0, 0.05, 0.05), Lawnmower(20.0, 5.0, 3, 0.5)):
        d = design_controller(trajectory, nominal, 60.0, ControllerConfig(spacing_s=SPACING_S))
        config = ControllerConfig(layout=layout, adaptation_gain=gain, acceleration_source=source,
                                  regressor_state=regressor_state, freeze_adaptation_on_saturation=freeze,
                                  theta_bound_factor=math.inf if bound is None else bound,
                                  adaptation_update=update, e_modification=e_mod,
                                  disturbance_adaptation=disturbance, disturbance_gain=50.0,
                                  restoring_adaptation=restoring, restoring_gain=3e4)
        fast, ref = (SqsAdaptiveController(d, nominal, config, trajectory) for _ in range(2))
        n_saturated = n_at_bound = 0
        for k in range(150):
            t = float(rng.uniform(-1.0, 65.0))
            eta, nu = on_reference(trajectory, t)
            scale = 0.3 if k % 5 == 0 else 0.01
            eta = eta + rng.normal(scale=scale, size=6)
            eta[5] = float(wrap_angle(eta[5]))
            nu = nu + rng.normal(scale=scale, size=6)
            # The same state for both; a last nu one period ago for 'measured'.
            fast.state = ref.state = dataclasses.replace(
                fast.state, nu_prev=nu - rng.normal(scale=1e-3, size=6))
            out_fast, out_ref = fast.step(t, eta, nu), ref.step_reference(t, eta, nu)
            _assert_outputs_close(out_fast, out_ref)
            np.testing.assert_allclose(fast.theta_hat, ref.theta_hat, rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(fast.state.disturbance_hat, ref.state.disturbance_hat,
                                       rtol=1e-12, atol=1e-13)
            assert fast.state.restoring_hat == pytest.approx(ref.state.restoring_hat, rel=1e-12, abs=1e-13)
            np.testing.assert_array_equal(fast.state.nu_prev, nu)
            n_saturated += out_fast.saturated
            n_at_bound += out_fast.n_at_bound > 0
        assert 0 < n_saturated < 150
        assert np.abs(fast.theta_hat).max() > 0.0
        if bound is not None:
            assert n_at_bound > 0  # the faces of the Theta box are reached (and counted alike)
        elif not disturbance:
            assert n_at_bound == 0  # no box at all
        assert disturbance == bool(np.abs(fast.state.disturbance_hat).max() > 0.0)
        assert restoring == (fast.state.restoring_hat != 0.0) == (fast.restoring_hat is not None)
        gram_fast, gram_ref = fast._fast.gram, ref._fast.gram
        assert float(np.abs(gram_fast - gram_ref).max()) <= 1e-12 * float(np.abs(gram_ref).max())
        health = fast.adaptation_summary()["adaptation"]
        assert health == ref.adaptation_summary()["adaptation"] or _close_health(health, ref)


def test_fast_step_is_deterministic_and_accepts_lists(helix, nominal, design):
    a = SqsAdaptiveController(design, nominal, ControllerConfig(layout="six", adaptation_gain=2e3))
    b = SqsAdaptiveController(design, nominal, ControllerConfig(layout="six", adaptation_gain=2e3))
    eta, nu = on_reference(helix, 4.0)
    eta = eta + 0.02
    for k in range(5):
        oa = a.step(4.0 + k * DT_S, eta, nu)
        ob = b.step(4.0 + k * DT_S, eta.tolist(), tuple(nu.tolist()))
        for field in dataclasses.fields(oa):
            assert np.array_equal(getattr(oa, field.name), getattr(ob, field.name)), field.name
    oa.commands[:] = 7.0  # outputs are fresh arrays: changing one changes nothing else
    assert not np.array_equal(a.step(5.0, eta, nu).commands, oa.commands)
    with pytest.raises(ConfigError, match="6 values"):
        a.step(5.0, eta[:5], nu)
    upright = eta.copy()
    upright[4] = math.pi / 2  # the Euler singularity: both paths refuse it
    for step in (a.step, a.step_reference):
        with pytest.raises(SingularityError):
            step(5.0, upright, nu)
