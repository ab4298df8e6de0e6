"""result.csv as other tools read it: the FMI cross-check convention's first column `time`,
so fmpy's read_csv and plot_result take the file as it is; the commands named as the plant
FMU names its inputs; no units in the names (they are in the docs and summary.json)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from sqs_cosim.cosim.observers import RESULT_COLUMNS
from sqs_cosim.experiment import load_experiment
from sqs_cosim.plots import read_result
from sqs_cosim.run_plan import RunOptions
from sqs_cosim.tracking_run import InProcessMode, run_tracking

DOCS = Path(__file__).resolve().parent.parent / "docs" / "experiments.md"


def test_fmpy_reads_and_plots_result_csv(tmp_path, monkeypatch):
    import plotly.graph_objects as go
    from fmpy.util import plot_result, read_csv

    # plot_result builds a plotly figure; writing it as an image would need kaleido's browser,
    # so the figure is kept as plotly's JSON instead.
    monkeypatch.setattr(go.Figure, "write_image", lambda figure, filename: Path(filename).write_text(figure.to_json()))
    summary = run_tracking(load_experiment().with_changes(duration_s=0.5), tmp_path / "run", InProcessMode(), options=RunOptions(plots=False, progress=False))
    csv = tmp_path / "run" / "result.csv"
    header = csv.read_text().splitlines()[0].split(",")
    assert header[0] == "time" and header == list(RESULT_COLUMNS)
    assert [f"thruster_cmd_{k}" for k in range(1, 9)] == [name for name in header if "cmd" in name]
    result = read_csv(str(csv))  # the FMI cross-check reader
    assert result.dtype.names[0] == "time" and result.size == summary["steps"] + 1 == 51  # and the stop time's
    ours = read_result(csv)
    for name in ("time", "x", "psi", "thruster_cmd_3", "thrust_8"):
        np.testing.assert_array_equal(result[name], ours[name])
    plot_result(result, names=["x", "y", "thruster_cmd_1"], filename=str(tmp_path / "figure.json"))
    figure = json.loads((tmp_path / "figure.json").read_text())
    assert [trace["name"] for trace in figure["data"]] == ["x", "y", "thruster_cmd_1"]
    # The units live in the summary's keys ...
    assert "rms_position_error_m" in summary and "sim_time_s" in summary


def test_the_docs_list_every_column_with_its_unit():
    text = DOCS.read_text(encoding="utf-8")
    section = text[text.index("`result.csv`'s columns"):text.index("`summary.json` holds")]
    for name in RESULT_COLUMNS:
        stem = re.sub(r"_\d$", "_1", name)  # a numbered family is listed by its first and last
        if name.endswith(("_ref",)) or name.startswith("e_"):
            continue  # listed as the families x_ref ... psi_ref and e_x ... e_psi
        assert f"`{stem}" in section or f" {name} " in section or f"`{name}`" in section or name in section, name
    for unit in ("(s)", "(m, NED)", "(rad, 3-2-1 Euler)", "(m/s)", "(rad/s)", "(N)"):
        assert unit in section, unit


def test_a_complete_run_ends_with_a_row_at_the_stop_time(tmp_path):
    """docs/results.md: the state at t = duration, the last period's commands held, n_saturated 0."""
    experiment = load_experiment()
    options = RunOptions(plots=False, progress=False)
    short = run_tracking(experiment.with_changes(duration_s=0.5), tmp_path / "short", InProcessMode(), options=options)
    run_tracking(experiment.with_changes(duration_s=0.6), tmp_path / "long", InProcessMode(), options=options)
    a, b = read_result(tmp_path / "short" / "result.csv"), read_result(tmp_path / "long" / "result.csv")
    assert a["time"][-1] == 0.5 and a["time"][-2] == 0.49 and len(a["time"]) == short["steps"] + 1
    assert b["time"][-1] == 0.6 and b["time"][50] == 0.5
    for name in ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r", "x_ref", "e_x", "e_psi"):
        assert a[name][-1] == b[name][50], name  # the state there, bit for bit the longer run's at 0.5 s
    for name in [f"thruster_cmd_{k}" for k in range(1, 9)] + [f"thrust_{k}" for k in range(1, 9)] + ["theta_hat_norm"]:
        assert a[name][-1] == a[name][-2], name  # the last period's, held to its end
    assert a["n_saturated"][-1] == 0.0
    assert short["final_position_error_m"] == np.linalg.norm([a["e_x"][-2], a["e_y"][-2], a["e_z"][-2]])  # the periods'
