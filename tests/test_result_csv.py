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
    assert result.dtype.names[0] == "time" and result.size == summary["steps"] == 50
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
