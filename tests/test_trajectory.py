"""Reference trajectories: closed forms, derivatives by finite differences, continuity."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate

from sqs_cosim.errors import ConfigError
from sqs_cosim.trajectory import (
    Helix,
    Lawnmower,
    Trajectory,
    anchored_spec,
    check_pitch_range,
    trajectory_from_spec,
)
from sqs_cosim.vehicle.kinematics import jacobian_inverse

H_S = 1e-4  # finite-difference step, s


def central(f, t, h=H_S):
    return (f(t + h) - f(t - h)) / (2.0 * h)


def assert_derivatives(traj, times, tol_dot=1e-7, tol_ddot=1e-7):
    for t in times:
        eta, eta_dot, eta_ddot = traj.evaluate(t)
        np.testing.assert_allclose(central(traj.eta, t), eta_dot, atol=tol_dot, err_msg=f"t={t}")
        np.testing.assert_allclose(central(traj.eta_dot, t), eta_ddot, atol=tol_ddot, err_msg=f"t={t}")


def test_helix_closed_form_is_the_papers():
    r, a, b = 5.0, 0.05, 0.05
    helix = Helix(r, a, b)
    t = 12.3
    eta, eta_dot, eta_ddot = helix.evaluate(t)
    np.testing.assert_allclose(
        eta, [r * math.cos(a * t), r * math.sin(a * t), b * t, 0, 0, math.pi / 2 + a * t]
    )
    np.testing.assert_allclose(eta_dot, [-r * a * math.sin(a * t), r * a * math.cos(a * t), b, 0, 0, a])
    np.testing.assert_allclose(eta_ddot, [-r * a * a * math.cos(a * t), -r * a * a * math.sin(a * t), 0, 0, 0, 0])
    assert isinstance(helix, Trajectory)


def test_helix_derivatives_by_finite_differences_and_psi_unbounded():
    helix = Helix(5.0, 0.05, 0.05, origin_ned_m=(1.0, -2.0, 3.0), heading_rad=0.7)
    assert_derivatives(helix, np.linspace(0.0, 300.0, 17))
    assert helix.eta(300.0)[5] > 4 * math.pi  # not wrapped


@pytest.mark.parametrize("omega", [0.05, -0.08])
def test_helix_heading_is_tangent_pure_surge(omega):
    helix = Helix(5.0, omega, 0.05)
    for t in (0.0, 40.0, 95.0):
        eta, eta_dot, _ = helix.evaluate(t)
        nu = jacobian_inverse(eta) @ eta_dot
        np.testing.assert_allclose(nu, [5.0 * abs(omega), 0, 0.05, 0, 0, omega], atol=1e-12)


def test_helix_rejects_bad_arguments():
    with pytest.raises(ConfigError, match="radius_m"):
        Helix(0.0, 0.05, 0.05)
    with pytest.raises(ConfigError, match="omega_rad_s"):
        Helix(5.0, 0.0, 0.05)
    with pytest.raises(ConfigError, match="climb_m_s"):
        Helix(5.0, 0.05, float("nan"))


def lawnmower(**kw):
    args = dict(leg_length_m=20.0, leg_spacing_m=5.0, n_legs=4, speed_m_s=0.25, origin_ned_m=(1.0, 2.0, 2.0),
                heading_rad=0.3)
    args.update(kw)
    return Lawnmower(**args)


def junctions(lm):
    times = []
    for k in range(lm.n_legs):
        start = k * lm.period_s
        times += [start, start + lm.leg_duration_s]
    return times


@pytest.mark.parametrize("turn_side", [1, -1])
def test_lawnmower_derivatives_by_finite_differences(turn_side):
    lm = lawnmower(turn_side=turn_side)
    rng = np.random.default_rng(3)
    times = np.concatenate([rng.uniform(-10.0, lm.duration_s + 20.0, 40),
                            [lm.leg_duration_s + 0.3 * lm.turn_duration_s,
                             lm.leg_duration_s + 0.5 * lm.turn_duration_s]])
    assert_derivatives(lm, times, tol_dot=1e-7, tol_ddot=1e-7)


def test_lawnmower_is_c2_at_every_junction():
    lm = lawnmower()
    eps = 1e-7
    for t in junctions(lm):
        before, after = lm.evaluate(t - eps), lm.evaluate(t + eps)
        for left, right in zip(before, after):
            np.testing.assert_allclose(left, right, atol=1e-6, err_msg=f"t={t}")
    # The turns really turn: peak yaw rate and lateral acceleration are not zero.
    mid = lm.evaluate(lm.leg_duration_s + 0.5 * lm.turn_duration_s)
    assert abs(mid[1][5]) > 0.1
    assert np.linalg.norm(mid[2][:2]) > 0.01


def test_lawnmower_geometry_legs_spacing_and_heading():
    lm = lawnmower()
    c, s = math.cos(0.3), math.sin(0.3)
    along, across = np.array([c, s]), np.array([-s, c])
    for k in range(lm.n_legs):
        eta0, eta_dot0, _ = lm.evaluate(k * lm.period_s)
        start = np.array([1.0, 2.0]) + k * 5.0 * across + (k % 2) * 20.0 * along
        np.testing.assert_allclose(eta0[:2], start, atol=1e-9)
        np.testing.assert_allclose(eta0[5], 0.3 + (k % 2) * math.pi, atol=1e-12)
        np.testing.assert_allclose(eta_dot0[:2], 0.25 * np.array([math.cos(eta0[5]), math.sin(eta0[5])]))
        assert eta0[2] == 2.0 and eta0[3] == 0.0 and eta0[4] == 0.0
    # Constant speed everywhere, heading tangent to the path.
    for t in np.linspace(0.0, lm.duration_s, 57):
        eta, eta_dot, _ = lm.evaluate(t)
        np.testing.assert_allclose(np.linalg.norm(eta_dot[:2]), 0.25, rtol=1e-12)
        np.testing.assert_allclose(math.atan2(eta_dot[1], eta_dot[0]), math.atan2(math.sin(eta[5]), math.cos(eta[5])), atol=1e-12)
    # After the last leg: straight on.
    eta_end, eta_dot_end, _ = lm.evaluate(lm.duration_s + 8.0)
    np.testing.assert_allclose(eta_end[:2], lm.eta(lm.duration_s)[:2] + 8.0 * eta_dot_end[:2], atol=1e-9)


def test_lawnmower_turn_position_is_the_integral_of_velocity():
    lm = lawnmower()
    t0 = lm.leg_duration_s
    for frac in (0.2, 0.5, 0.9):
        t1 = t0 + frac * lm.turn_duration_s
        dx = scipy.integrate.quad(lambda t: lm.eta_dot(t)[0], t0, t1, epsabs=1e-13)[0]
        dy = scipy.integrate.quad(lambda t: lm.eta_dot(t)[1], t0, t1, epsabs=1e-13)[0]
        np.testing.assert_allclose(lm.eta(t1)[:2] - lm.eta(t0)[:2], [dx, dy], atol=1e-10)


def test_lawnmower_rejects_bad_arguments():
    with pytest.raises(ConfigError, match="n_legs"):
        lawnmower(n_legs=0)
    with pytest.raises(ConfigError, match="speed_m_s"):
        lawnmower(speed_m_s=-1.0)
    with pytest.raises(ConfigError, match="turn_side"):
        lawnmower(turn_side=2)
    with pytest.raises(ConfigError, match="origin_ned_m"):
        lawnmower(origin_ned_m=(1.0, 2.0))


def test_spec_round_trip_and_unknown_kind():
    for traj in (Helix(5.0, 0.05, 0.05, origin_ned_m=(1, 2, 3)), lawnmower(n_legs=3), Helix(5.0, -0.05, 0.0, heading_rad=1),
                 Helix(5.0, 0.05, 0.05, anchor="vehicle")):
        again = trajectory_from_spec(traj.spec())
        for t in (0.0, 33.3, 250.0):
            for a, b in zip(traj.evaluate(t), again.evaluate(t)):
                np.testing.assert_array_equal(a, b)
    with pytest.raises(ConfigError, match="unknown kind"):
        trajectory_from_spec({"kind": "spiral"})
    with pytest.raises(ConfigError, match="helix"):
        trajectory_from_spec({"kind": "helix", "radius_m": 5.0})


class _Pitching:
    """A test trajectory whose pitch ramps through 90 degrees at t = 9 s."""

    def evaluate(self, t_s):
        rate = math.radians(10.0)
        return np.array([0, 0, 0, 0, rate * t_s, 0.0]), np.array([0, 0, 0, 0, rate, 0.0]), np.zeros(6)

    def eta(self, t_s):
        return self.evaluate(t_s)[0]

    eta_dot = eta_ddot = eta

    def spec(self):
        return {"kind": "pitching"}


def test_pitch_reaching_90_degrees_is_rejected():
    check_pitch_range(_Pitching(), 0.0, 8.5)
    with pytest.raises(ConfigError, match="pitch"):
        check_pitch_range(_Pitching(), 0.0, 20.0)
    check_pitch_range(Helix(5.0, 0.05, 0.05), 0.0, 150.0)


@pytest.mark.parametrize("spec, message", [
    ({"kind": "helix", "radius_m": 1.0, "omega_rad_s": 0.1, "climb_m_s": 0.0, "center_m": [0, 0, 0]},
     "trajectory 'helix': unknown key 'center_m'; its keys are radius_m, omega_rad_s, climb_m_s, origin_ned_m "
     "(optional), heading_rad (optional), anchor (optional) (docs/experiments.md#trajectories)"),
    ({"kind": "lawnmower", "speed_m_s": 0.5},
     "trajectory 'lawnmower': missing keys 'leg_length_m', 'leg_spacing_m', 'n_legs'; its keys are leg_length_m, "
     "leg_spacing_m, n_legs, speed_m_s, turn_side (optional), origin_ned_m (optional), heading_rad (optional), "
     "anchor (optional) (docs/experiments.md#trajectories)"),
    ({"kind": "helix", "radius_m": 1.0, "omega_rad_s": 0.1, "climb_m_s": 0.0, "anchor": "boat"},
     'trajectory: \'anchor\' must be "vehicle" (start where the vehicle is when the run starts), got \'boat\''),
    ({"kind": "lawnmower", "leg_length_m": 1.0, "leg_spacing_m": 1.0, "n_legs": 1, "speed_m_s": 0.5,
      "anchor": "vehicle", "heading_rad": 1.0},
     'trajectory: anchor = "vehicle" takes the start position and heading from the vehicle; remove heading_rad, '
     'or remove anchor'),
])
def test_a_trajectory_key_mistake_lists_the_kinds_keys(spec, message):
    """Issue #23: 'Helix.__init__() got an unexpected keyword argument' leaked Python."""
    with pytest.raises(ConfigError) as refused:
        trajectory_from_spec(spec)
    assert str(refused.value) == message


def test_the_docs_list_every_key_of_every_kind():
    from pathlib import Path

    from sqs_cosim.trajectory import _KINDS, _keys_of

    text = (Path(__file__).resolve().parent.parent / "docs" / "experiments.md").read_text()
    table = text[text.index("## Trajectories"):text.index("## Manipulators")]
    for kind, cls in _KINDS.items():
        assert f"| `{kind}` |" in table
        for key in _keys_of(cls):
            assert f"| `{key}` |" in table, key


# -- placement: a rigid motion of the kind's own shape ---------------------------------------

def _rz(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _shapes():
    return [dict(kind="helix", radius_m=5.0, omega_rad_s=0.05, climb_m_s=0.05),
            dict(kind="helix", radius_m=2.0, omega_rad_s=-0.2, climb_m_s=-0.1),
            dict(kind="lawnmower", leg_length_m=20.0, leg_spacing_m=5.0, n_legs=3, speed_m_s=0.5),
            dict(kind="lawnmower", leg_length_m=8.0, leg_spacing_m=2.0, n_legs=2, speed_m_s=0.3, turn_side=-1)]


@pytest.mark.parametrize("shape", _shapes(), ids=lambda s: f"{s['kind']}-{s.get('omega_rad_s', s.get('turn_side', 1))}")
@pytest.mark.parametrize("origin, heading", [((12.0, -7.5, 3.0), 2.2), ((0.0, 0.0, 0.0), -0.4), ((-3.0, 4.0, 1.0), None),
                                             (None, 7.0)])
def test_a_placed_trajectory_is_the_shape_rotated_about_down_then_translated(shape, origin, heading):
    """p = o + R_z(D) (p_shape - p_shape(0)), psi = psi_shape + D, D = heading - psi_shape(0);
    p_dot, p_ddot rotated by R_z(D), angle rates and roll/pitch as the shape's (closed form)."""
    own = trajectory_from_spec(shape)
    extra = {} if origin is None else {"origin_ned_m": list(origin)}
    extra |= {} if heading is None else {"heading_rad": heading}
    placed = trajectory_from_spec(shape | extra)
    eta00 = own.eta(0.0)
    delta = 0.0 if heading is None else heading - eta00[5]
    R = _rz(delta)
    o = eta00[:3] if origin is None else np.array(origin)
    for t in np.linspace(-5.0, 90.0, 23):
        eta, eta_dot, eta_ddot = own.evaluate(float(t))
        p_eta, p_dot, p_ddot = placed.evaluate(float(t))
        np.testing.assert_allclose(p_eta[:3], o + R @ (eta[:3] - eta00[:3]), atol=1e-11, err_msg=f"t={t}")
        np.testing.assert_allclose(p_eta[3:], eta[3:] + [0.0, 0.0, delta], atol=1e-12)
        np.testing.assert_allclose(p_dot[:3], R @ eta_dot[:3], atol=1e-12)
        np.testing.assert_allclose(p_ddot[:3], R @ eta_ddot[:3], atol=1e-12)
        np.testing.assert_array_equal(p_dot[3:], eta_dot[3:])
        np.testing.assert_array_equal(p_ddot[3:], eta_ddot[3:])
        np.testing.assert_array_equal(placed.eta(float(t)), p_eta)  # the fast path is the same pose
        # Invariants: speed, the body-frame velocity J^-1 eta_dot, the distance from the start.
        np.testing.assert_allclose(jacobian_inverse(p_eta) @ p_dot, jacobian_inverse(eta) @ eta_dot, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(p_eta[:3] - o), np.linalg.norm(eta[:3] - eta00[:3]), atol=1e-11)
    start = placed.eta(0.0)
    np.testing.assert_allclose(start[:3], o, atol=1e-12)
    np.testing.assert_allclose(start[5], eta00[5] if heading is None else heading, atol=1e-12)
    assert_derivatives(placed, np.linspace(0.5, 80.0, 9))


def test_without_placement_keys_a_trajectory_is_its_shape_bit_for_bit():
    helix = Helix(5.0, 0.05, 0.05)
    a = 0.05
    for t in (0.0, 12.3, 150.0):
        np.testing.assert_array_equal(helix.eta(t), [5.0 * math.cos(a * t), 5.0 * math.sin(a * t), 0.05 * t, 0.0, 0.0,
                                                    math.pi / 2 + a * t])


def test_anchor_vehicle_places_the_start_at_the_vehicle_pose():
    spec = dict(kind="helix", radius_m=5.0, omega_rad_s=0.05, climb_m_s=0.05, anchor="vehicle")
    pending = trajectory_from_spec(spec)
    assert pending.anchor == "vehicle"
    np.testing.assert_array_equal(pending.eta(3.0), Helix(5.0, 0.05, 0.05).eta(3.0))  # until anchored: the shape's
    vehicle = np.array([3.0, -4.0, 2.5, 0.1, -0.05, -2.0])
    resolved = anchored_spec(spec, vehicle)
    assert "anchor" not in resolved and resolved["origin_ned_m"] == [3.0, -4.0, 2.5] and resolved["heading_rad"] == -2.0
    anchored = trajectory_from_spec(resolved)
    start = anchored.eta(0.0)
    np.testing.assert_allclose(start, [3.0, -4.0, 2.5, 0.0, 0.0, -2.0], atol=1e-12)  # level: roll, pitch not taken
    # The same path, moved: speed and body velocity as the unanchored one's.
    np.testing.assert_allclose(jacobian_inverse(anchored.eta(40.0)) @ anchored.eta_dot(40.0),
                               jacobian_inverse(pending.eta(40.0)) @ pending.eta_dot(40.0), atol=1e-12)


@pytest.mark.parametrize("trajectory", [
    Helix(5.0, 0.05, 0.05), Helix(5.0, -0.05, 0.05, origin_ned_m=(1.0, -2.0, 3.0), heading_rad=0.4),
    lawnmower(),
], ids=["helix", "placed helix", "lawnmower"])
def test_reference_is_evaluate_end_to_end_bit_for_bit(trajectory):
    """`reference` fills the controller's C buffer in place of `evaluate`: the same 18 values."""
    for t in (0.0, 0.03, 12.3, 150.0):
        assert np.array_equal(np.asarray(trajectory.reference(t), dtype=float),
                              np.concatenate(trajectory.evaluate(t)))
        assert np.array_equal(trajectory.eta(t), trajectory.evaluate(t)[0])
