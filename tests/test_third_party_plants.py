"""Plant FMUs made by other tools, each behind its own mapping file: built at test time by
PythonFMU (FMI 2.0), pythonfmu3 (FMI 3.0 co-simulation and model exchange), and one
published on PyPI (crane-fmu's HarmonicOscillator6D). The built ones implement our physics
(sqs_cosim.vehicle.dynamics under RK4 at 1 ms) in other conventions, so through their
mappings the closed loop must give our own FMU's trajectory to round-off."""

from __future__ import annotations

import math
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from sqs_cosim.cli import main
from sqs_cosim.cosim.execution import ConstantCommands, run_execution
from sqs_cosim.cosim.timebase import Timebase
from sqs_cosim.experiment import load_experiment
from sqs_cosim.mapping.mapped_plant import MappedPlant
from sqs_cosim.mapping.plant_mapping import load_mapping, mapping_from_dict
from sqs_cosim.plots import read_result
from sqs_cosim.run_plan import PlantSource, RunOptions
from sqs_cosim.tracking_run import InProcessMode, run_tracking
from sqs_cosim.vehicle.kinematics import rotation_body_to_ned

HERE = Path(__file__).parent / "third_party_fmus"
DURATION_S = 2.0
INITIAL_ERROR = np.array([0.1, -0.1, 0.05, 0.02, -0.03, 0.05])
STATE = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")


def experiment(initial_error):
    return load_experiment().with_changes(duration_s=DURATION_S, initial_error=np.asarray(initial_error, dtype=float))


@pytest.fixture(scope="module")
def our_runs(tmp_path_factory):
    """Our FMU's runs of the same experiments: {initial error given: result}."""
    out = tmp_path_factory.mktemp("ours")
    runs = {}
    for name, error in (("zero", np.zeros(6)), ("offset", INITIAL_ERROR)):
        run_tracking(experiment(error), out / name, InProcessMode(), options=RunOptions(plots=False, progress=False))
        runs[name] = read_result(out / name / "result.csv")
    return runs


@pytest.mark.parametrize("plant, mapping_file, error", [
    ("enu", "enu_flu_newton_plant.toml", "offset"),        # PythonFMU, FMI 2: ENU/FLU, Euler, thrust in N
    ("quaternion", "ned_quaternion_rpm_plant.toml", "offset"),  # pythonfmu3 CS: quaternion, world velocities, rpm
    ("me", "me_plant.toml", "zero"),                       # pythonfmu3 ME: our RK4 integrates it
])
def test_a_third_party_plant_tracks_the_helix_like_ours(third_party_fmus, our_runs, tmp_path, plant,
                                                       mapping_file, error):
    mapping = load_mapping(HERE / mapping_file)
    initial = INITIAL_ERROR if error == "offset" else np.zeros(6)
    summary = run_tracking(experiment(initial), tmp_path / plant, InProcessMode(),
                           PlantSource.fmu(third_party_fmus[plant], mapping), RunOptions(plots=False, progress=False))
    assert summary["complete"] and summary["steps"] == 200
    assert summary["mapping"] == mapping.origin
    theirs, ours = read_result(tmp_path / plant / "result.csv"), our_runs[error]
    # The experiment's initial state reached the FMU through the mapping's start values ...
    np.testing.assert_allclose([theirs[n][0] for n in STATE], [ours[n][0] for n in STATE], atol=1e-12)
    # ... and the closed loop follows ours: same physics, other conventions and tool.
    for name in STATE:
        np.testing.assert_allclose(theirs[name], ours[name], atol=1e-9, rtol=0, err_msg=name)
    position_gap = np.sqrt(sum((theirs[n] - ours[n]) ** 2 for n in "xyz"))
    assert position_gap.max() < 1e-6
    np.testing.assert_allclose(theirs["thrust_1"], ours["thrust_1"], atol=1e-9)
    assert summary["final_position_error_m"] < 0.05


# -- crane-fmu's HarmonicOscillator6D, open loop against its closed form ----------------------

def harmonic_oscillator_fmu() -> Path:
    """crane-fmu installs its example FMUs into site-packages/examples."""
    path = Path(sysconfig.get_paths()["purelib"]) / "examples" / "HarmonicOscillator6D.fmu"
    if not path.is_file():
        pytest.fail(f"crane-fmu's HarmonicOscillator6D.fmu not found at {path}; pip install crane-fmu")
    return path


K, C = 100.0, 2.0  # spring and damper set through the mapping's [parameters]; unit masses
OSCILLATOR_MAPPING = {
    "plant": {"name": "crane-fmu HarmonicOscillator6D as a 6-DOF plant"},
    # Six forces/torques in N (N.m), one per degree of freedom, fed from thrusters 1..6; the FMU
    # labels them "dimensionless", which the mapping states (without it the check refuses them).
    "inputs": {"thrusters": {"variables": [f"f[{i}]" for i in range(6)], "quantity": "thrust_n",
                             "unit": "dimensionless"}},
    "outputs": {"position": ["x[0]", "x[1]", "x[2]"], "euler": ["x[3]", "x[4]", "x[5]"],
                "linear_velocity": ["v[0]", "v[1]", "v[2]"], "linear_velocity_frame": "world",
                "angular_velocity": ["v[3]", "v[4]", "v[5]"], "angular_velocity_frame": "euler_rates"},
    "start": {"position": ["x[0]", "x[1]", "x[2]"], "euler": ["x[3]", "x[4]", "x[5]"],
              "linear_velocity": ["v[0]", "v[1]", "v[2]"], "angular_velocity": ["v[3]", "v[4]", "v[5]"]},
    "parameters": {**{f"k[{i}]": K for i in range(6)}, **{f"c[{i}]": C for i in range(6)}},
}


def test_crane_harmonic_oscillator_runs_open_loop_through_a_mapping():
    """m x'' + c x' + k x = F per axis (crane-fmu's oscillator.py), from rest:
    x(t) = F/k [1 - e^{-a t} (cos wd t + a/wd sin wd t)], a = c/2m, wd = sqrt(k/m - a^2)."""
    vehicle = load_experiment().vehicle()
    mapping = mapping_from_dict(OSCILLATOR_MAPPING, origin="oscillator mapping")
    commands = np.array([0.5, -0.3, 0.2, 0.1, -0.1, 0.15, 0.0, 0.0])
    omega = commands * vehicle.omega_max_rad_s
    force = vehicle.c_th_n_s2 * omega * np.abs(omega)  # the thrust curve, N
    timebase = Timebase.from_seconds(0.01, 0.01)

    class Recorder:
        def __init__(self):
            self.rows = []

        def on_step(self, record):
            self.rows.append((record.time_s, record.eta, record.nu))

        def on_finish(self, outcome):
            self.outcome = outcome

    recorder = Recorder()
    with MappedPlant(harmonic_oscillator_fmu(), mapping, vehicle, np.zeros(6), np.zeros(6)) as plant:
        outcome = run_execution(plant, ConstantCommands(commands), timebase, 150, [recorder])
        final_eta, final_nu = plant.eta.copy(), plant.nu.copy()
    assert outcome.complete
    a, wd = C / 2, math.sqrt(K - (C / 2) ** 2)
    t = outcome.sim_time_s
    decay = math.exp(-a * t)
    x = force[:6] / K * (1 - decay * (math.cos(wd * t) + a / wd * math.sin(wd * t)))
    x_dot = force[:6] / K * decay * (K / wd) * math.sin(wd * t)
    scale = np.abs(force[:6]).max() / K
    # Its integrator is scipy's RK45 at atol 1e-3 per step: closed form to a few per mille.
    np.testing.assert_allclose(final_eta, x, atol=5e-3 * scale)
    # Velocities: world-frame linear and Euler-rate angular, converted to body and back.
    R = rotation_body_to_ned(*final_eta[3:])
    np.testing.assert_allclose(R @ final_nu[:3], x_dot[:3], atol=2e-2 * scale * wd)
    assert recorder.rows[0][1].tolist() == [0.0] * 6  # started at rest, as the start values said


def test_fmu_check_passes_a_fitting_mapping_and_lists_what_a_partial_one_lacks(third_party_fmus, tmp_path, capsys):
    from sqs_cosim.cli import main

    fmu = third_party_fmus["quaternion"]
    assert main(["fmu", "check", str(fmu), "--mapping", str(HERE / "ned_quaternion_rpm_plant.toml")]) == 0
    lines = capsys.readouterr().out.splitlines()
    # Its speeds are stated in rpm; nothing else has a unit (a quaternion needs none): one warning.
    assert lines[0].endswith(": 0 errors, 1 warning")
    assert lines[1].startswith("  warning: mapping: the FMU declares no unit for 18 mapped variables (north, east, ")
    # Without [start] (every role optional) and with a misspelt output: the one error, with the candidates.
    text = (HERE / "ned_quaternion_rpm_plant.toml").read_text()
    partial = tmp_path / "partial.toml"
    partial.write_text(text[:text.index("[start]")].replace('"vel_east"', '"vel_est"'))
    assert main(["fmu", "check", str(fmu), "--mapping", str(partial)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith(": 1 error, 1 warning") and len(lines) == 3
    assert lines[1].startswith("  error: mapping: outputs.linear_velocity[2]: the FMU has no variable 'vel_est'; "
                               "candidates: vel_east, ")


def test_fmu_check_warns_of_validator_findings_a_run_does_not_mind(third_party_fmus, capsys):
    """PythonFMU writes no InitialUnknowns: fmpy's validator says so, and the plant runs
    (test_a_third_party_plant_tracks_the_helix_like_ours), so fmu check passes it with a warning."""
    from sqs_cosim.cli import main

    assert main(["fmu", "check", str(third_party_fmus["enu"]), "--mapping", str(HERE / "enu_flu_newton_plant.toml")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith(": 0 errors, 2 warnings")
    assert lines[1].startswith("  warning: FMI: ModelStructure/InitialUnknowns does not contain the expected set")
    assert lines[2].startswith("  warning: mapping: the FMU declares no unit for ")  # PythonFMU writes none


def test_a_foreign_fmu_without_a_mapping_gets_a_runnable_hint(third_party_fmus, tmp_path, capsys):
    """Issue #23: the hint read 'sqs-cosim fmu check FMU --mapping built-in mapping', which fails."""
    fmu = third_party_fmus["enu"]
    assert main(["run", "--in-process", "--duration", "1", "--fmu", str(fmu), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"sqs-cosim: error: mapping built-in mapping does not fit {fmu.name}: ")
    assert err.endswith(f" more: run 'sqs-cosim fmu check {fmu}')") and "--mapping" not in err
