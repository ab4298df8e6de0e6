"""The navigation filter (`cosim.nav_filter`, `cosim.navigation`) against closed forms: its
covariance converges to the discrete Riccati equation's solution of its own F, Q, H, R; a run
whose truth follows the filter's model has errors of that covariance; a constant-velocity run
converges to the truth; and with every sensor lost it never outputs a non-finite estimate,
says so, and its covariance grows (to its bound)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from sqs_cosim.cosim import nav_filter
from sqs_cosim.cosim.navigation import Navigation, Perception, validate_navigation
from sqs_cosim.cosim.sensors import Measurement, make_sensors, validate_sensor

DT_S = 0.1
SIGMA_A = 0.2             # m/s^2
STD_P, STD_V = 0.5, 0.05  # m, m/s
H = np.vstack((nav_filter.H_POSITION, nav_filter.H_VELOCITY))
R = np.diag([STD_P ** 2] * 3 + [STD_V ** 2] * 3)


def _riccati_prior() -> np.ndarray:
    """P = F P F^T - F P H^T (H P H^T + R)^-1 H P F^T + Q (the prior's steady state)."""
    f, q = nav_filter.transition(DT_S), nav_filter.process_noise(DT_S, SIGMA_A)
    return solve_discrete_are(f.T, H.T, q, R)


def test_the_covariance_converges_to_the_discrete_riccati_solution():
    x, p = np.zeros(6), np.eye(6) * 100.0
    for _ in range(2000):
        x, p = nav_filter.predict(x, p, DT_S, SIGMA_A)
        prior = p
        x, p, accepted = nav_filter.update(x, p, np.zeros(6), H, R)
        assert accepted
    np.testing.assert_allclose(prior, _riccati_prior(), rtol=1e-9, atol=1e-14)


def test_a_truth_of_the_filters_model_has_errors_of_its_steady_state_covariance():
    """Truth driven by the model's own white acceleration; 20000 steps after the transient.
    The errors are correlated in time, so the empirical variances are held within 10 %."""
    rng = np.random.default_rng(11)
    f = nav_filter.transition(DT_S)
    g = np.vstack((DT_S ** 2 / 2 * np.eye(3), DT_S * np.eye(3)))  # Q = sigma_a^2 G G^T
    truth = np.array([0.0, 0.0, 5.0, 0.3, -0.2, 0.05])
    x, p = truth.copy(), np.eye(6)
    errors = []
    for k in range(20500):
        truth = f @ truth + g @ (SIGMA_A * rng.standard_normal(3))
        x, p = nav_filter.predict(x, p, DT_S, SIGMA_A)
        z = H @ truth + np.sqrt(np.diag(R)) * rng.standard_normal(6)
        x, p, _ = nav_filter.update(x, p, z, H, R)
        if k >= 500:
            errors.append(x - truth)
    errors = np.array(errors)
    prior = _riccati_prior()
    s = H @ prior @ H.T + R
    posterior = prior - prior @ H.T @ np.linalg.solve(s, H @ prior)
    np.testing.assert_allclose(p, posterior, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(np.var(errors, axis=0), np.diag(posterior), rtol=0.1)
    assert np.all(np.abs(errors.mean(axis=0)) < 4 * np.sqrt(np.diag(posterior)) / np.sqrt(len(errors) / 50))


def test_a_constant_velocity_run_converges_to_the_truth():
    """A fix of the position alone, from a wrong start: the velocity is learnt from the fixes."""
    rng = np.random.default_rng(2)
    velocity = np.array([0.4, -0.3, 0.1])
    x, p = np.zeros(6), np.diag([1.0] * 3 + [1.0] * 3)
    for k in range(1, 3001):
        truth_p = velocity * k * DT_S
        x, p = nav_filter.predict(x, p, DT_S, 0.001)
        x, p, _ = nav_filter.update(x, p, truth_p + STD_P * rng.standard_normal(3), nav_filter.H_POSITION,
                                    np.eye(3) * STD_P ** 2)
    np.testing.assert_allclose(x[3:], velocity, atol=5 * np.sqrt(p[3, 3]))
    np.testing.assert_allclose(x[:3], velocity * 3000 * DT_S, atol=5 * np.sqrt(p[0, 0]))
    assert np.sqrt(p[3, 3]) < 0.005


def _navigation(mode: str = "filter"):
    sensors = make_sensors([validate_sensor(t, "test") for t in (
        {"kind": "ahrs", "rate_hz": 10.0}, {"kind": "dvl", "seabed_depth_m": 20.0, "velocity_std_m_s": 0.01},
        {"kind": "depth", "rate_hz": 10.0}, {"kind": "position", "rate_hz": 1.0, "transceiver_ned_m": [0, 0, 0]},
    )], seed=0)
    return Navigation(validate_navigation({"mode": mode}, "test"), sensors), sensors


def test_with_every_sensor_lost_the_filter_stays_finite_says_so_and_grows_its_covariance():
    navigation, _ = _navigation()
    eta, nu = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]), np.array([0.5, 0.0, 0.1, 0.0, 0.0, 0.0])
    largest = []
    for k in range(0, 2000):  # 10^6 s of periods of 500 s, no measurement delivered
        out_eta, out_nu = navigation.step(k * 500_000_000, [], eta, nu)
        assert np.all(np.isfinite(out_eta)) and np.all(np.isfinite(out_nu))
        largest.append(np.max(np.diag(navigation.covariance)))
    assert navigation.lost_periods == 1999  # every period after the first second
    # it grows, up to its bound (where the scaling leaves rounding)
    assert largest[1] > largest[0] and np.all(np.diff(largest) >= -1e-9 * nav_filter.MAX_VARIANCE)
    assert np.max(np.diag(navigation.covariance)) == pytest.approx(nav_filter.MAX_VARIANCE)
    # and a fix after the loss is taken, finite: from 5e5 m of dead reckoning to within its
    # own error (1 % of the slant range the filter believes in)
    before = float(np.linalg.norm(out_eta[:3] - eta[:3]))
    fix = Measurement("position", 3, 0, 0, eta[:3].copy(), np.full(3, 0.1))
    out_eta, _ = navigation.step(2000 * 500_000_000, [fix], eta, nu)
    assert before > 1e5 and np.all(np.isfinite(out_eta)) and np.linalg.norm(out_eta[:3] - eta[:3]) < 1e-4 * before


def test_a_measurement_that_cannot_be_fused_is_refused_and_counted():
    navigation, _ = _navigation()
    eta, nu = np.zeros(6), np.zeros(6)
    navigation.step(0, [], eta, nu)
    bad = Measurement("depth", 2, 0, 0, np.array([np.nan]), np.array([0.01]))
    out_eta, out_nu = navigation.step(10_000, [bad], eta, nu)
    assert navigation.rejected_updates == 1 and np.all(np.isfinite(out_eta)) and np.all(np.isfinite(out_nu))
    x, p, accepted = nav_filter.update(np.zeros(6), np.eye(6), np.zeros(3), nav_filter.H_POSITION, -np.eye(3) * 10)
    assert not accepted and np.array_equal(p, np.eye(6))


def test_held_holds_each_channels_latest_measurement_and_truth_where_none_measures():
    sensors = make_sensors([validate_sensor({"kind": "depth", "rate_hz": 10.0}, "test")], seed=0)
    navigation = Navigation(validate_navigation({"mode": "held"}, "test"), sensors)
    eta, nu = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]), np.arange(6.0)
    navigation.step(0, [], eta, nu)
    depth = Measurement("depth", 0, 0, 0, np.array([3.5]), np.array([0.001]))
    moved = eta + 1.0
    out_eta, out_nu = navigation.step(10_000, [depth], moved, nu + 1)
    assert out_eta.tolist() == [2.0, 3.0, 3.5, 1.1, 1.2, 1.3] and out_nu.tolist() == (nu + 1).tolist()
    out_eta, _ = navigation.step(20_000, [], moved + 1, nu)
    assert out_eta[2] == 3.5  # held until the next depth


def test_perception_delivers_a_measurement_at_its_delivery_time_and_not_before():
    sensors = make_sensors([validate_sensor({"kind": "depth", "rate_hz": 1.0, "latency_ms": 250.0,
                                             "resolution_m": 0.0}, "test")], seed=0)
    perception = Perception(sensors, Navigation(validate_navigation({"mode": "held"}, "test"), sensors))
    eta, nu = np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0]), np.zeros(6)
    seen = []
    for k in range(0, 60):  # 10 ms periods; the depth changes after the sample at t = 0
        t_us = k * 10_000
        truth = eta.copy()
        truth[2] = 2.0 + 0.01 * k
        seen.append(perception.navigate(t_us, truth, nu)[0][2])
    assert seen[:25] == [2.0] * 25 and seen[25] == 2.0  # the t = 0 sample (2.0) arrives at 250 ms
    assert sensors[0].counts == {"samples": 1, "delivered": 1, "dropped": 0, "lost": 0}
