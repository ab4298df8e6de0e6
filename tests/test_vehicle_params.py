"""Vehicle TOML loading: the default values, and every invalid file names its key."""

import re
import tomllib

import numpy as np
import pytest

from sqs_cosim.errors import ConfigError
from sqs_cosim.vehicle.vehicle_file import default_vehicle_path, load_vehicle, vehicle_from_dict


def default_dict() -> dict:
    return tomllib.loads(default_vehicle_path().read_text())


def test_default_vehicle_holds_the_bluerov2_heavy_values():
    p = load_vehicle()
    assert p.name == "BlueROV2 Heavy"
    assert (p.mass_kg, p.weight_n, p.buoyancy_n) == (11.5, 112.8, 114.8)
    np.testing.assert_array_equal(p.r_g_m, [0.0, 0.0, 0.02])
    np.testing.assert_array_equal(p.added_mass, [-5.5, -12.7, -14.57, -0.12, -0.12, -0.12])
    np.testing.assert_array_equal(p.linear_damping, [-4.03, -6.22, -5.18, -0.07, -0.07, -0.07])
    np.testing.assert_array_equal(p.quadratic_damping, [-18.18, -21.66, -36.99, -1.55, -1.55, -1.55])
    assert p.configuration.shape == (6, 8)
    assert p.layouts == {"heavy8": (1, 2, 3, 4, 5, 6, 7, 8), "six": (2, 3, 4, 6, 7, 8)}
    assert p.max_thrust_n == pytest.approx(40.0)


def test_params_are_immutable():
    p = load_vehicle()
    with pytest.raises(ValueError):
        p.added_mass[0] = 1.0
    with pytest.raises(AttributeError):
        p.mass_kg = 3.0  # type: ignore[misc]


def test_scaled_nominal_model_scales_only_hydrodynamics():
    p = load_vehicle()
    q = p.scaled(0.5, 0.5)
    np.testing.assert_allclose(q.added_mass, 0.5 * p.added_mass)
    np.testing.assert_allclose(q.quadratic_damping, 0.5 * p.quadratic_damping)
    assert q.mass_kg == p.mass_kg and q.configuration is p.configuration


def _edit(path: tuple[str, ...], value=None, delete=False) -> dict:
    data = default_dict()
    node = data
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


@pytest.mark.parametrize(
    "path, value, delete, message",
    [
        (("rigid_body", "mass_kg"), None, True, "missing key 'rigid_body.mass_kg'"),
        (("added_mass",), None, True, "missing table [added_mass]"),
        (("rigid_body", "mass_kg"), "heavy", False, "'rigid_body.mass_kg' must be a number, got str"),
        (("rigid_body", "mass_kg"), -1.0, False, "'rigid_body.mass_kg' must be positive"),
        (("rigid_body", "mass_kg"), 0, False, "'rigid_body.mass_kg' must be positive"),
        (("rigid_body", "inertia_kg_m2"), [0.16, 0.16], False, "'rigid_body.inertia_kg_m2' must be a list of 3"),
        (("rigid_body", "mass_kgs"), 1.0, False, "unknown key 'rigid_body.mass_kgs'"),
        (("hydrodynamics",), {}, False, "unknown table [hydrodynamics]"),
        (("linear_damping", "Z_w"), 5.18, False, "'linear_damping.Z_w' = 5.18 would add energy"),
        (("added_mass", "X_udot"), 20.0, False, "mass matrix M = M_RB + M_A is not positive definite"),
        (("thrusters", "layouts", "four"), [1, 2, 3, 4], False, "'thrusters.layouts.four' cannot produce every wrench"),
        (("thrusters", "layouts", "bad"), [0, 9], False, "'thrusters.layouts.bad' must list distinct thruster numbers"),
    ],
)
def test_invalid_vehicle_names_the_key(path, value, delete, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        vehicle_from_dict(_edit(path, value, delete), origin="v.toml")


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read vehicle file .*nope.toml"):
        load_vehicle(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[rigid_body\nmass_kg = 1\n")
    with pytest.raises(ConfigError, match="is not valid TOML"):
        load_vehicle(bad)


def test_another_vehicle_is_another_file(tmp_path):
    text = default_vehicle_path().read_text().replace("mass_kg = 11.5", "mass_kg = 13.0")
    other = tmp_path / "heavier.toml"
    other.write_text(text)
    assert load_vehicle(other).mass_kg == 13.0
