"""The master through run_execution: multirate stepping, integer time over a million steps,
real-time pacing, manipulators, and a run stopped by Ctrl-C."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sqs_cosim.cli import main
from sqs_cosim.cosim.execution import ConstantCommands, run_execution
from sqs_cosim.cosim.fmu_plant import FmuPlant
from sqs_cosim.cosim.manipulators import OceanCurrent, make_manipulators, validate_manipulator
from sqs_cosim.cosim.pacing import RealTimePacer
from sqs_cosim.cosim.timebase import Timebase
from sqs_cosim.errors import ConfigError
from sqs_cosim.experiment import default_experiment_path, load_experiment
from sqs_cosim.plots import read_result
from sqs_cosim.run_plan import RunOptions
from sqs_cosim.tracking_run import InProcessMode, run_tracking


class CountingPlant:
    """A trivial plant slave: it only checks the times it is stepped at."""

    def __init__(self):
        self.eta, self.nu = np.zeros(6), np.zeros(6)
        self.quaternion, self.thrust_n = np.array([1.0, 0, 0, 0]), np.zeros(8)
        self.steps = 0
        self.bad_times = 0

    def set_commands(self, commands):
        pass

    def set_current(self, current):
        pass

    def step(self, time_s, step_s):
        self.bad_times += time_s != self.steps / 1000
        self.steps += 1


def test_multirate_plant_1ms_x10_equals_10ms_x1_bit_for_bit(tmp_path):
    """The FMU's RK4 runs at 1 ms inside either way, with the commands held over the period:
    ten 1 ms doSteps do exactly the arithmetic of one 10 ms doStep, so the runs are identical."""
    base = load_experiment().with_changes(duration_s=3.0, initial_error=np.array([0.2, 0.0, 0.1, 0.0, 0.05, 0.1]))
    for name, step in (("fine", 0.001), ("coarse", 0.01)):
        summary = run_tracking(base.with_changes(plant_step_s=step), tmp_path / name, InProcessMode(), options=RunOptions(plots=False, progress=False))
        assert summary["steps"] == 300 and summary["plant_steps"] == 300 * round(0.01 / step)
    assert (tmp_path / "fine" / "result.csv").read_bytes() == (tmp_path / "coarse" / "result.csv").read_bytes()


def test_integer_time_through_run_execution_over_a_million_plant_steps():
    plant = CountingPlant()
    outcome = run_execution(plant, ConstantCommands(np.zeros(8)), Timebase.from_seconds(0.001, 0.01), 1_000_000)
    assert outcome.complete and plant.steps == 1_000_000 and plant.bad_times == 0
    assert outcome.sim_time_s == 1000.0 and outcome.controller_steps == 100_000


def test_pacer_targets_come_from_the_origin_so_lateness_never_accumulates():
    now = [0.0]

    def clock():  # a fake wall clock that ticks 10 us per reading (so the spin ends)
        now[0] += 1e-5
        return now[0]

    pacer = RealTimePacer(2.0, clock=clock, sleep=lambda s: now.__setitem__(0, now[0] + s))
    pacer.start()
    assert pacer.wait_until(1.0) == 0.0 and now[0] == pytest.approx(0.5, abs=1e-4)
    now[0] = 1.5  # a slow period: 0.5 s late for sim time 2 (due at 1.0)
    assert pacer.wait_until(2.0) == pytest.approx(0.5, abs=1e-4)
    assert pacer.wait_until(4.0) == 0.0 and now[0] == pytest.approx(2.0, abs=1e-4)  # on the origin's schedule
    assert pacer.overruns == 1 and pacer.max_lateness_s == pytest.approx(0.5)
    with pytest.raises(ConfigError, match="real-time factor must be positive"):
        RealTimePacer(0.0)


@pytest.mark.slow  # paced on the wall clock: 5 s and 1 s
@pytest.mark.parametrize("factor, wall_s, tolerance", [(1.0, 5.0, 0.02), (5.0, 1.0, 0.05)])
def test_realtime_runs_take_sim_time_over_factor(tmp_path, capsys, factor, wall_s, tolerance):
    out = tmp_path / "paced"
    args = ["run", "--in-process", "--duration", "5", "--no-plots", "--out", str(out), "--realtime", str(factor)]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["wall_time_s"] == pytest.approx(wall_s, rel=tolerance)
    assert summary["realtime_factor"] == factor
    assert summary["overruns"] >= 0 and summary["max_lateness_ms"] >= 0
    assert "overruns" in capsys.readouterr().out


# -- manipulators ------------------------------------------------------------------------------

def test_current_table_interpolates_linearly_and_holds_its_ends():
    current = OceanCurrent(validate_manipulator(
        {"kind": "current", "times_s": [1.0, 3.0], "velocities_ned_m_s": [[0.0, 0.0, 0.0], [0.2, -0.4, 0.1]]}, "m"))
    np.testing.assert_allclose(current.at(0.0), [0, 0, 0])
    np.testing.assert_allclose(current.at(2.5), [0.15, -0.3, 0.075])
    np.testing.assert_allclose(current.at(9.0), [0.2, -0.4, 0.1])


def test_an_ocean_current_reaches_the_plant_and_carries_it(plant_fmus):
    manipulators = make_manipulators([{"kind": "current", "velocity_ned_m_s": [0.3, 0.0, 0.0]}])
    with FmuPlant(plant_fmus[2]) as plant:
        outcome = run_execution(plant, ConstantCommands(np.zeros(8)), Timebase.from_seconds(0.01, 0.01), 500,
                                manipulators=manipulators)
        assert outcome.complete
        assert plant.nu[0] > 0.1 and plant.eta[0] > 0.2  # dragged north by the water


def test_a_stuck_thruster_holds_its_value_from_its_time_on(plant_fmus):
    manipulators = make_manipulators([validate_manipulator(
        {"kind": "thruster_failure", "thruster": 3, "from_s": 0.5, "value": 0.0}, "m")])
    records = []

    class Keep:
        def on_step(self, record):
            records.append(record)

        def on_finish(self, outcome):
            pass

    with FmuPlant(plant_fmus[2]) as plant:
        run_execution(plant, ConstantCommands(np.full(8, 0.3)), Timebase.from_seconds(0.01, 0.01), 100, [Keep()],
                      manipulators=manipulators)
    before = [r for r in records if r.time_s < 0.5]
    after = [r for r in records if r.time_s >= 0.5]
    assert all(r.thrust_n[2] > 3.0 and r.commands[2] == 0.3 for r in before)
    assert all(r.thrust_n[2] == 0.0 and r.commands[2] == 0.0 for r in after) and len(after) == 50
    assert all(r.thrust_n[1] > 3.0 for r in after)  # the others still push


def _config_with(tmp_path, text):
    path = tmp_path / "exp.toml"
    path.write_text(default_experiment_path().read_text() + "\n" + text)
    return path


def test_sensor_noise_is_seeded_recorded_and_leaves_the_true_state_in_the_csv(tmp_path):
    config = _config_with(tmp_path, '[[manipulator]]\nkind = "sensor_noise"\nseed = 4\nposition_std_m = 0.002\n'
                                    'attitude_std_rad = 0.001\n[[manipulator]]\nkind = "current"\n'
                                    'velocity_ned_m_s = [0.05, 0.0, 0.0]\n')
    experiment = load_experiment(config).with_changes(duration_s=2.0)
    a = run_tracking(experiment, tmp_path / "a", InProcessMode(), options=RunOptions(plots=False, progress=False))
    b = run_tracking(experiment, tmp_path / "b", InProcessMode(), options=RunOptions(plots=False, progress=False))
    clean = run_tracking(experiment.with_changes(manipulators=()), tmp_path / "clean",
                         InProcessMode(), options=RunOptions(plots=False, progress=False))
    assert (tmp_path / "a" / "result.csv").read_bytes() == (tmp_path / "b" / "result.csv").read_bytes()
    assert (tmp_path / "a" / "result.csv").read_bytes() != (tmp_path / "clean" / "result.csv").read_bytes()
    on_disk = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert [m["kind"] for m in on_disk["manipulators"]] == ["sensor_noise", "current"]
    assert on_disk["manipulators"][0]["seed"] == 4 and clean["manipulators"] == []
    # The recorder writes the true state: the first row is the noiseless initial state.
    assert read_result(tmp_path / "a" / "result.csv")["x"][0] == read_result(tmp_path / "clean" / "result.csv")["x"][0]
    assert a["complete"] and b["complete"] and a["final_position_error_m"] < 0.05


@pytest.mark.parametrize("text, message", [
    ('kind = "tsunami"', "[[manipulator]] #1: 'kind' must be one of current, thruster_failure, sensor_noise"),
    ('kind = "thruster_failure"\nthruster = 9', "[[manipulator]] #1: 'thruster' must be a thruster number 1..8, got 9"),
    ('kind = "sensor_noise"\nposition_std_m = 0.1', "[[manipulator]] #1: 'seed' must be an integer"),
    ('kind = "current"\nvelocity_ned_m_s = [0.1, 0.2]', "'velocity_ned_m_s' must be 3 finite numbers"),
    ('kind = "current"\nvelocity_ned_m_s = [0.1, 0.2, 0.0]\nspeed = 1', "unknown key 'speed' for kind 'current'"),
])
def test_bad_manipulator_tables_fail_naming_the_key(tmp_path, text, message):
    with pytest.raises(ConfigError) as info:
        load_experiment(_config_with(tmp_path, "[[manipulator]]\n" + text))
    assert message in str(info.value)
