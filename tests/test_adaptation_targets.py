"""Issue 12's targets on the plant FMU, in-process: the adaptation holds on another vehicle,
from large initial errors without the guards, under sensor noise without the box, and under a
current with disturbance adaptation; the paper's table keeps its 7x. Each test is a few
150 s (or 600 s) runs of the shipped helix experiment at 100 Hz; `python -m bench adaptation`
runs the wider tables of docs/benchmarks.md."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sqs_cosim.controller.config import nominal_vehicle_path
from sqs_cosim.cosim.manipulators import validate_manipulator
from sqs_cosim.experiment import load_experiment
from sqs_cosim.plots import read_result
from sqs_cosim.tracking_run import run_in_process

pytestmark = pytest.mark.slow  # 150-600 s of simulated time per run, 1.5-6 s of wall time

NOISE = {"kind": "sensor_noise", "seed": 12, "position_std_m": 0.02, "attitude_std_rad": 0.01,
         "velocity_std_m_s": 0.02, "rate_std_rad_s": 0.01}
CURRENT = {"kind": "current", "velocity_ned_m_s": [0.5, 0.0, 0.0]}
NO_GUARDS = {"theta_bound_factor": math.inf, "freeze_adaptation_on_saturation": False}


def run(tmp_path, name, experiment_changes=None, **controller):
    experiment = load_experiment().with_changes(**(experiment_changes or {}), controller=controller)
    return run_in_process(experiment, tmp_path / name, plots=False, progress=False)


def rms_final_third(summary) -> float:
    return summary["rms_position_error_final_third_m"]


def test_the_papers_table_keeps_seven_times(tmp_path):
    """Six thrusters, zero initial error, shipped defaults: Gamma = 2e3 against 0."""
    fixed = run(tmp_path, "g0", adaptation_gain=0.0, layout="six")
    adaptive = run(tmp_path, "g2e3", adaptation_gain=2e3, layout="six")
    assert fixed["complete"] and adaptive["complete"]
    assert rms_final_third(fixed) >= 7.0 * rms_final_third(adaptive)
    assert rms_final_third(adaptive) == pytest.approx(0.343e-3, rel=0.05)  # the paper's figure kept
    assert adaptive["adaptation"]["steps_at_bound"] < 150  # < 1 % of the steps on a face of the box


def test_another_vehicle_ten_times_the_damping(tmp_path):
    """Plant: bluerov2_heavy_damped (10x damping, +5 % buoyancy); nominal model: the Heavy x 0.5.

    With Theta alone (the shipped defaults) adaptation cuts the horizontal error eightfold;
    the depth offset stays, since a buoyancy error is not in Theta and the climb (0.05 m/s)
    hardly excites the heave damping: 3x on the 3-D error. Disturbance adaptation holds the
    buoyancy too: 15x and more against the fixed-gain law."""
    plant = {"vehicle_path": nominal_vehicle_path("bluerov2_heavy_damped")}
    fixed = run(tmp_path, "g0", plant, adaptation_gain=0.0, nominal_vehicle="bluerov2_heavy")
    adaptive = run(tmp_path, "g2e3", plant, adaptation_gain=2e3, nominal_vehicle="bluerov2_heavy")
    both = run(tmp_path, "dist", plant, adaptation_gain=2e3, nominal_vehicle="bluerov2_heavy",
               disturbance_adaptation=True)
    assert fixed["complete"] and adaptive["complete"] and both["complete"]

    def horizontal_and_depth(name):
        r = read_result(tmp_path / name / "result.csv")
        last = r["time"] >= r["time"][-1] * 2.0 / 3.0
        return (float(np.sqrt(np.mean(r["e_x"][last] ** 2 + r["e_y"][last] ** 2))),
                float(np.mean(r["e_z"][last])))

    (h_fixed, z_fixed), (h_adaptive, z_adaptive) = horizontal_and_depth("g0"), horizontal_and_depth("g2e3")
    assert h_fixed >= 6.0 * h_adaptive  # measured 8.3x: 43.9 -> 5.3 mm
    assert rms_final_third(fixed) >= 2.5 * rms_final_third(adaptive)  # measured 3.1x: 46.2 -> 15.0 mm
    assert z_fixed > 0.01 and z_adaptive > 0.01  # the vehicle floats ~14 mm high either way
    assert rms_final_third(fixed) >= 10.0 * rms_final_third(both)  # measured 17x: 46.2 -> 2.7 mm
    # c = 50 admits the 20x-nominal damping; in the first 17 s X_udot leans on the sign face
    # (zero added mass) and M_q for 2 s: 1652 steps of 15000, none later.
    assert adaptive["adaptation"]["steps_at_bound"] < 2000
    d_hat = both["adaptation"]["disturbance_hat_final"]
    assert d_hat[2] < -5.0  # the 5.7 N of extra buoyancy (plus the heave damping it absorbs), up


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_large_initial_error_converges_without_box_or_freeze(tmp_path, sign):
    """1 m and 0.3 rad on every axis, no projection, no freeze, 100 Hz: the normalized update
    converges where the paper's law (its Euler step, no e-modification, same setting) diverges."""
    error = {"initial_error": sign * np.array([1.0, 1.0, 1.0, 0.3, 0.3, 0.3])}
    normalized = run(tmp_path, "normalized", error, **NO_GUARDS)
    assert normalized["complete"]
    assert rms_final_third(normalized) < 0.02 and normalized["final_position_error_m"] < 0.02  # measured < 1 mm
    assert normalized["adaptation"]["theta_hat_norm_final"] < 50.0
    euler = run(tmp_path, "euler", {**error, "duration_s": 30.0}, adaptation_update="euler", e_modification=0.0,
                **NO_GUARDS)
    assert euler["final_position_error_m"] > 0.5  # winds up and stays saturated (metres off)


def test_sensor_noise_without_the_box(tmp_path):
    """Noise of 0.02 m, 0.01 rad, 0.02 m/s, 0.01 rad/s over 600 s, no projection: adaptation is
    no worse than 1.2x Gamma = 0 and Theta_hat stays bounded (the e-modification)."""
    noisy = {"duration_s": 600.0, "manipulators": (validate_manipulator(NOISE, "noise"),)}
    fixed = run(tmp_path, "g0", noisy, adaptation_gain=0.0, theta_bound_factor=math.inf)
    adaptive = run(tmp_path, "g2e3", noisy, theta_bound_factor=math.inf)
    assert fixed["complete"] and adaptive["complete"] and adaptive["saturated_steps"] == 0
    assert rms_final_third(adaptive) <= 1.2 * rms_final_third(fixed)  # measured 1.05x
    health = adaptive["adaptation"]
    assert health["theta_hat_norm_final"] < 50.0  # measured 33 (78 without e-modification)
    assert health["theta_hat_drift_final_third"] < 15.0  # measured 8.9: sway and heave damping still creep


def test_current_with_disturbance_adaptation(tmp_path):
    flowing = {"manipulators": (validate_manipulator(CURRENT, "current"),)}
    fixed = run(tmp_path, "g0", flowing, adaptation_gain=0.0)
    adaptive = run(tmp_path, "dist", flowing, disturbance_adaptation=True)
    assert rms_final_third(fixed) > 0.01  # 14.7 mm: nothing integrates a constant disturbance
    assert rms_final_third(adaptive) <= 3e-3  # measured 1.2 mm
    f_north = adaptive["adaptation"]["disturbance_hat_final"][0]
    assert f_north > 5.0  # the current pushes north
