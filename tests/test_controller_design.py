"""Offline design: the controller's model, its linearization, SQS (Eqs. 4, 6-9), the regressor,
the Design file, and the controller config."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sqs_cosim.controller import quadratic_stabilization
from sqs_cosim.controller.config import (
    ControllerConfig,
    controller_config_from_dict,
)
from sqs_cosim.controller.linearize import linearize_analytic, linearize_numeric
from sqs_cosim.controller.model import (
    NominalModel,
    input_gain,
    unforced_acceleration,
    xi_from_state,
)
from sqs_cosim.controller.model import state_derivative as model_derivative
from sqs_cosim.controller.offline_design import Design, design_controller, nominal_times
from sqs_cosim.controller.regressor import regressor, theta_error
from sqs_cosim.errors import ConfigError
from sqs_cosim.trajectory import Helix
from sqs_cosim.vehicle import dynamics
from sqs_cosim.vehicle.kinematics import jacobian, jacobian_derivative
from sqs_cosim.vehicle.vehicle_file import load_vehicle

I6 = np.eye(6)


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def helix():
    return Helix(5.0, 0.05, 0.05)  # our choices of r, a, b


def random_state(rng):
    eta = np.concatenate([rng.normal(size=3), rng.uniform(-0.8, 0.8, 3)])
    nu = rng.normal(scale=0.5, size=6)
    return eta, nu


# --- model -------------------------------------------------------------------------------

@pytest.mark.parametrize("factor", [1.0, 0.5])
def test_model_matches_the_vehicle_equations(vehicle, factor):
    params = vehicle.scaled(factor, factor)
    model = NominalModel.from_params(params)
    rng = np.random.default_rng(7)
    for _ in range(5):
        eta, nu = random_state(rng)
        tau = rng.normal(scale=20.0, size=6)
        xi = xi_from_state(eta, nu)
        nu_dot = dynamics.body_acceleration(params, eta, nu, tau)
        eta_ddot = jacobian(eta) @ nu_dot + jacobian_derivative(eta, nu) @ nu
        tau_breve = input_gain(model, eta) @ tau
        np.testing.assert_allclose(model_derivative(model, xi, tau_breve),
                                   np.concatenate([jacobian(eta) @ nu, eta_ddot]), atol=1e-10)


# --- linearization -------------------------------------------------------------------------

@pytest.mark.parametrize("factor", [1.0, 0.5])
def test_analytic_linearization_equals_central_differences(vehicle, helix, factor):
    model = NominalModel.from_params(vehicle.scaled(factor, factor))
    rng = np.random.default_rng(11)
    # Helix points have v = p = q = 0, where |nu| nu has a kink that central differences see
    # as an O(step) error; offset them slightly (the exact points are checked loosely below).
    helix_points = [np.concatenate(helix.evaluate(t)[:2]) for t in (0.0, 37.0, 140.0)]
    points = [xi + 0.01 for xi in helix_points]
    for xi in helix_points:
        A21, A22 = linearize_analytic(model, xi)
        N21, N22 = linearize_numeric(model, xi)
        np.testing.assert_allclose(A21, N21, atol=1e-4)
        np.testing.assert_allclose(A22, N22, atol=1e-4)
    for _ in range(6):
        eta, nu = random_state(rng)
        points.append(xi_from_state(eta, nu))
    for xi in points:
        A21, A22 = linearize_analytic(model, xi)
        N21, N22 = linearize_numeric(model, xi)
        scale = max(1.0, np.abs(N21).max(), np.abs(N22).max())
        np.testing.assert_allclose(A21, N21, atol=1e-7 * scale)
        np.testing.assert_allclose(A22, N22, atol=1e-7 * scale)
        assert np.all(A21[:, :3] == 0.0)  # nothing depends on position


# --- SQS -------------------------------------------------------------------------------------

def test_paper_choices_give_the_papers_w():
    W = quadratic_stabilization.common_lyapunov_matrix(quadratic_stabilization.PAPER_CHOICES)
    np.testing.assert_allclose(W, np.block([[I6, -I6], [-I6, 2 * I6]]), atol=1e-14)
    W_inv = np.linalg.inv(W)
    np.testing.assert_allclose(W_inv, np.block([[2 * I6, I6], [I6, I6]]), atol=1e-12)
    np.testing.assert_allclose(quadratic_stabilization.input_matrix().T @ W_inv, np.hstack([I6, I6]), atol=1e-12)
    assert quadratic_stabilization.PAPER_CHOICES.is_paper_choice()


def test_choices_are_validated():
    def choices(**changes):
        return dataclasses.replace(quadratic_stabilization.PAPER_CHOICES, **changes)

    with pytest.raises(ConfigError, match="'F' must be Hurwitz"):
        choices(F=np.diag([-1, -1, -1, -1, -1, 0.1]))
    with pytest.raises(ConfigError, match="'Q0' must be negative definite"):
        choices(Q0=np.diag([-2, -2, -2, -2, -2, 1.0]))
    with pytest.raises(ConfigError, match="'R' must be positive definite"):
        choices(R=0.0)
    with pytest.raises(ConfigError, match="'R' must be symmetric"):
        choices(R=I6 + np.triu(np.ones((6, 6)), 1))
    with pytest.raises(ConfigError, match="'A12' must be invertible"):
        choices(A12=0.0)
    with pytest.raises(ConfigError, match="6x6"):
        choices(F=np.eye(3))
    with pytest.raises(ConfigError, match="'Q0' must be a scalar or a 6x6 matrix, got 'big'"):
        choices(Q0="big")


def helix_linearizations(vehicle, helix, factor):
    model = NominalModel.from_params(vehicle.scaled(factor, factor))
    return [linearize_analytic(model, np.concatenate(helix.evaluate(t)[:2])) for t in (0.0, 20.0, 75.0)]


def test_closed_form_equals_general_algorithm(vehicle, helix):
    rng = np.random.default_rng(5)
    cases = helix_linearizations(vehicle, helix, 1.0) + helix_linearizations(vehicle, helix, 0.5)
    cases += [(rng.normal(size=(6, 6)), rng.normal(size=(6, 6))) for _ in range(5)]
    for A21, A22 in cases:
        general = quadratic_stabilization.gamma_general(A21, A22, quadratic_stabilization.PAPER_CHOICES)
        closed = quadratic_stabilization.gamma_closed_form(A21, A22)
        assert closed == pytest.approx(general, rel=1e-10, abs=1e-10)


def test_gamma_i_is_the_exact_threshold_of_eq4(vehicle, helix):
    W = quadratic_stabilization.common_lyapunov_matrix()
    for A21, A22 in helix_linearizations(vehicle, helix, 0.5):
        g = quadratic_stabilization.gamma_closed_form(A21, A22)
        assert quadratic_stabilization.stability_margin(A21, A22, W, g * (1 + 1e-6)) < 0.0
        assert quadratic_stabilization.stability_margin(A21, A22, W, g * (1 - 1e-4)) > 0.0
        # The variant with A22 untransposed in q_i is not the threshold here (A22 is not
        # symmetric on the helix); it is larger on this vehicle, hence merely conservative.
        assert np.abs(A22 - A22.T).max() > 1.0
        q_bad = 2 * I6 + A21.T - A22
        q2 = 2 * (A22 + A22.T) - (A21 + A21.T)
        assert np.linalg.eigvalsh(q2 + 0.5 * q_bad.T @ q_bad).max() > g * 1.05


def test_general_algorithm_with_other_choices(vehicle, helix):
    rng = np.random.default_rng(9)
    X = rng.normal(size=(6, 6))
    F = -3.0 * I6 + 0.5 * (X - X.T)  # Hurwitz (symmetric part -3 I)
    Y = rng.normal(size=(6, 6))
    Q0 = -(Y @ Y.T + I6)
    R = np.diag(rng.uniform(0.5, 2.0, 6))
    choices = quadratic_stabilization.SqsChoices(F=F, Q0=Q0, R=R)
    W = quadratic_stabilization.common_lyapunov_matrix(choices)
    assert np.linalg.eigvalsh(W).min() > 0.0
    np.testing.assert_allclose(F @ W[:6, :6] + W[:6, :6] @ F.T, Q0, atol=1e-10)  # Eq. 6
    for A21, A22 in helix_linearizations(vehicle, helix, 0.5):
        g = quadratic_stabilization.gamma_general(A21, A22, choices)
        assert quadratic_stabilization.stability_margin(A21, A22, W, g + 1e-6 * abs(g), choices) < 0.0
        assert quadratic_stabilization.stability_margin(A21, A22, W, g - 1e-3 * abs(g), choices) > 0.0


def test_choose_gamma():
    assert quadratic_stabilization.choose_gamma(np.array([3.0, 5.0, 4.0]), 1.1) == pytest.approx(5.5)
    assert quadratic_stabilization.choose_gamma(np.array([-3.0, -1.0]), 1.5) == 1.5
    with pytest.raises(ConfigError, match="gamma_margin"):  # checked once, in the settings
        ControllerConfig(gamma_margin=1.0)


# --- design ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def helix_design(vehicle, helix):
    return design_controller(helix, vehicle.scaled(0.5, 0.5), 60.0, ControllerConfig(spacing_s=5.0, gamma_margin=1.1))


def test_design_satisfies_eq4_at_every_nominal_point(helix_design):
    d = helix_design
    assert d.n_points == 13
    np.testing.assert_allclose(d.t_nominal_s, np.arange(13) * 5.0)
    assert d.gamma == pytest.approx(1.1 * d.gamma_i.max())
    assert d.gamma_i[d.index_of_max_gamma] == d.gamma_i.max()
    assert d.time_of_max_gamma_s == d.t_nominal_s[d.index_of_max_gamma]
    for i in range(d.n_points):
        assert quadratic_stabilization.stability_margin(d.A21[i], d.A22[i], d.W, d.gamma) < 0.0
    # Our figures for the helix and the 50 % BlueROV2 Heavy model (recorded in the report).
    assert 55.0 < d.gamma_i.min() <= d.gamma_i.max() < 62.0


def test_design_nominal_inputs_are_eq20(vehicle, helix, helix_design):
    model = NominalModel.from_params(vehicle.scaled(0.5, 0.5))
    for i in (0, 4, 12):
        eta, eta_dot, eta_ddot = helix.evaluate(helix_design.t_nominal_s[i])
        xi = np.concatenate([eta, eta_dot])
        np.testing.assert_array_equal(helix_design.xi_r[i], xi)
        np.testing.assert_allclose(helix_design.tau_r[i], eta_ddot - unforced_acceleration(model, xi))


def test_design_save_load_round_trips_exactly(helix_design, tmp_path):
    path = tmp_path / "design.npz"
    helix_design.save(path)
    again = Design.load(path)
    assert again.equals(helix_design)
    assert again.gamma == helix_design.gamma and again.trajectory_spec == helix_design.trajectory_spec
    (tmp_path / "bad.npz").write_bytes(b"not a design")
    with pytest.raises(ConfigError, match=r"bad.npz is not a controller design \(.npz\) file; make one with "):
        Design.load(tmp_path / "bad.npz")
    (tmp_path / "truncated.npz").write_bytes(path.read_bytes()[:3000])
    with pytest.raises(ConfigError, match=r"truncated.npz is damaged or incomplete \(.*\); make one with 'sqs-cosim"):
        Design.load(tmp_path / "truncated.npz")
    with pytest.raises(ConfigError, match=r"cannot read controller design .*missing.npz: No such file"):
        Design.load(tmp_path / "missing.npz")


def test_interval_index_and_nominal_times(helix_design):
    d = helix_design
    assert d.interval_index(0.0) == 0
    assert d.interval_index(4.99) == 0
    assert d.interval_index(500 * 0.01) == 1
    assert d.interval_index(12.0) == 2
    assert d.interval_index(1e4) == d.n_points - 1
    np.testing.assert_allclose(nominal_times(12.0, 5.0), [0.0, 5.0, 10.0, 15.0])
    np.testing.assert_allclose(nominal_times(10.0, 5.0), [0.0, 5.0, 10.0])
    with pytest.raises(ConfigError, match="spacing_s"):  # checked once, in the settings
        ControllerConfig(spacing_s=0.0)


def test_design_rejects_a_trajectory_through_90_degrees_pitch(vehicle):
    class Pitching:
        def evaluate(self, t_s):
            return np.array([0, 0, 0, 0, 0.2 * t_s, 0.0]), np.array([0, 0, 0, 0, 0.2, 0]), np.zeros(6)

        def spec(self):
            return {"kind": "pitching"}

    with pytest.raises(ConfigError, match="pitch"):
        design_controller(Pitching(), vehicle, 20.0, ControllerConfig(spacing_s=5.0))


# --- regressor ---------------------------------------------------------------------------

@pytest.mark.parametrize("factors", [(0.5, 0.5), (1.3, 0.7), (1.0, 1.0)])
def test_regressor_times_theta_is_true_minus_nominal_dynamics(vehicle, factors):
    nominal = vehicle.scaled(*factors)
    theta = theta_error(vehicle, nominal)
    rng = np.random.default_rng(13)
    for _ in range(10):
        eta, nu = random_state(rng)
        nu_dot = rng.normal(size=6)
        true_side = dynamics.mass_matrix(vehicle) @ nu_dot + dynamics.hydro_forces(vehicle, eta, nu)
        nominal_side = dynamics.mass_matrix(nominal) @ nu_dot + dynamics.hydro_forces(nominal, eta, nu)
        np.testing.assert_allclose(regressor(nu, nu_dot) @ theta, true_side - nominal_side, atol=1e-11)


def test_regressor_columns_are_the_parameters_partial_derivatives(vehicle):
    """Column k of Phi is d(force)/d(parameter k): perturb one parameter at a time."""
    rng = np.random.default_rng(17)
    eta, nu = random_state(rng)
    nu_dot = rng.normal(size=6)
    Phi = regressor(nu, nu_dot)

    def force(p):
        return dynamics.mass_matrix(p) @ nu_dot + dynamics.hydro_forces(p, eta, nu)

    import dataclasses
    for k in range(18):
        group, j = divmod(k, 6)
        name = ("added_mass", "linear_damping", "quadratic_damping")[group]
        values = getattr(vehicle, name).copy()
        values[j] += 1.0
        bumped = dataclasses.replace(vehicle, **{name: values})
        np.testing.assert_allclose(force(bumped) - force(vehicle), Phi[:, k], atol=1e-11)


# --- config ------------------------------------------------------------------------------

def test_config_defaults_and_table():
    c = ControllerConfig()
    assert c.adaptation_gain == 2000.0 and c.dt_s == 0.01 and c.gamma_margin == 1.1
    assert c.nominal_added_mass_factor == 0.5 and c.nominal_damping_factor == 0.5
    # Issue 12: the default box admits a vehicle with 20x the nominal damping (was 3).
    assert c.theta_bound_factor == 50.0 and c.freeze_adaptation_on_saturation is True
    assert controller_config_from_dict({"theta_bound_factor": 2}).theta_bound_factor == 2.0
    assert controller_config_from_dict({"theta_bound_factor": float("inf")}).theta_bound_factor \
        == float("inf")
    np.testing.assert_array_equal(c.gamma_vector(), np.full(18, 2000.0))
    c2 = controller_config_from_dict({"adaptation_gain": list(range(18)), "layout": "six"})
    np.testing.assert_array_equal(c2.gamma_vector(), np.arange(18.0))
    assert c2.choices().is_paper_choice()


@pytest.mark.parametrize(
    "table, message",
    [
        ({"adaptation_gain": -1.0}, "'adaptation_gain'"),
        ({"adaptation_gain": [1.0] * 17}, "'adaptation_gain'"),
        ({"R": -1.0}, "'R' must be positive definite"),
        ({"Q0": 2.0}, "'Q0' must be negative definite"),
        ({"F": 1.0}, "'F' must be Hurwitz"),
        ({"gamma_margin": 0.9}, "'gamma_margin'"),
        ({"dt_s": 0.0}, "'dt_s'"),
        ({"spacing_s": "5"}, "'spacing_s'"),
        ({"acceleration_source": "guess"}, "'acceleration_source'"),
        ({"gamma": 3.0}, "unknown key 'gamma'"),
        ({"theta_bound_factor": 0.9}, "'theta_bound_factor'"),
        ({"theta_bound_factor": "3"}, "'theta_bound_factor'"),
        ({"theta_bound_factor": float("nan")}, "'theta_bound_factor'"),
        ({"theta_bound_factor": True}, "'theta_bound_factor'"),
        ({"freeze_adaptation_on_saturation": 1}, "'freeze_adaptation_on_saturation'"),
    ],
)
def test_config_errors_name_the_key(table, message):
    with pytest.raises(ConfigError, match=message):
        controller_config_from_dict(table, origin="exp.toml [controller]")


def read_controller_table(path):
    """The [controller] table of a TOML file, as an experiment file's is read."""
    import tomllib

    return controller_config_from_dict(tomllib.loads(path.read_text())["controller"],
                                       origin=f"{path} [controller]")


def test_config_from_toml(tmp_path):
    path = tmp_path / "exp.toml"
    path.write_text(
        "[controller]\nadaptation_gain = 5000.0\nspacing_s = 2.5\nlayout = \"six\"\n"
        "R = [[1,0,0,0,0,0],[0,1,0,0,0,0],[0,0,1,0,0,0],[0,0,0,1,0,0],[0,0,0,0,1,0],[0,0,0,0,0,2]]\n"
    )
    c = read_controller_table(path)
    assert c.adaptation_gain == 5000.0 and c.spacing_s == 2.5 and c.layout == "six"
    assert c.choices().R[5, 5] == 2.0
    path.write_text("[controller]\ntheta_bound_factor = inf\nfreeze_adaptation_on_saturation = false\n")
    c = read_controller_table(path)
    assert c.theta_bound_factor == float("inf") and c.freeze_adaptation_on_saturation is False
    path.write_text("[controller]\ntheta_bound_factor = 0.5\n")
    with pytest.raises(ConfigError, match=r"exp.toml \[controller\].*'theta_bound_factor'"):
        read_controller_table(path)
    path.write_text("[controller]\nR = 0.0\n")
    with pytest.raises(ConfigError, match=r"exp.toml \[controller\].*'R'"):
        read_controller_table(path)
