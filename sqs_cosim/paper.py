"""The paper's experiment (Kumar, Dasgupta & Kumar 2008, Sec. 6, Figs. 5 and 6): the helix
with the six-thruster configuration, Gamma in {0, 2e3 I, 5e3 I}, from zero initial error
(Fig. 5) and from a nonzero one (Fig. 6). The initial error is our choice (the text we have
does not give it).

The six cases run through the sweep engine (`sqs_cosim.sweep`), in parallel on a Dask
cluster, each case's folder kept as out_dir/<case>/ for the figures."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .cosim.summary import write_summary
from .experiment import Experiment
from .output_paths import make_output_folder
from .plots import plot_error_panels, read_result
from .results_lock import results_folder_lock
from .sweep.cases import Case, CaseResolver
from .sweep.cluster import ClusterOptions, dask_client
from .sweep.engine import run_cases

GAMMAS = (0.0, 2e3, 5e3)
PAPER_LAYOUT = "six"
# Our choice: 0.5 m in each position, 0.1 / 0.15 / 0.2 rad in roll, pitch, yaw (|dp| = 0.87 m).
PAPER_INITIAL_ERROR = (0.5, 0.5, 0.5, 0.1, 0.15, 0.2)
FIGURES = {False: ("fig5.png", "Fig. 5: zero initial error"), True: ("fig6.png", "Fig. 6: nonzero initial error")}
SETTINGS = tuple((initial_error, gamma) for initial_error in (False, True) for gamma in GAMMAS)


def case_name(gamma: float, initial_error: bool) -> str:
    return f"gamma_{gamma:g}_{'initial_error' if initial_error else 'zero_error'}"


def paper_cases(base: Experiment) -> list[Case]:
    """The six cases, in the table's order: Fig. 5's three Gammas, then Fig. 6's."""
    resolver = CaseResolver({}, base.origin)
    cases = []
    for initial_error, gamma in SETTINGS:
        experiment = base.with_changes(
            initial_error=np.array(PAPER_INITIAL_ERROR if initial_error else (0.0,) * 6),
            controller={"adaptation_gain": gamma, "layout": PAPER_LAYOUT},
        )
        name = case_name(gamma, initial_error)
        cases.append(resolver.case_of(experiment, len(cases) + 1, f"{base.origin}: paper case {name}", folder=name))
    return cases


def _case_summary(out_dir: Path, case: Case, gamma: float, initial_error: bool, figures: dict[str, Any]) -> dict:
    """The case's full summary.json (as its run wrote it), or its figures if it never ran."""
    path = out_dir / case.folder_name / "summary.json"
    summary = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else dict(figures)
    return {**summary, "Gamma": gamma, "initial_error": initial_error}


def run_paper(base: Experiment, out_dir: Path, progress: bool | None = None,
              cluster: ClusterOptions | None = None) -> list[dict[str, Any]]:
    """Run the six cases into out_dir/<case>/, draw fig5.png and fig6.png, write
    paper_summary.json; return the cases (Gamma, initial_error, and the summary keys)."""
    cases = paper_cases(base)  # checked before the cluster starts
    make_output_folder(out_dir)
    with results_folder_lock(out_dir):  # one writer, as every results folder
        return _run_paper(cases, out_dir, progress, cluster)


def _run_paper(cases: list[Case], out_dir: Path, progress: bool | None,
               cluster: ClusterOptions | None) -> list[dict[str, Any]]:
    settings = {case.id: setting for case, setting in zip(cases, SETTINGS)}
    finished: dict[str, dict[str, Any]] = {}

    def on_result(case: Case, result) -> None:
        initial_error, gamma = settings[case.id]
        finished[case.id] = _case_summary(out_dir, case, gamma, initial_error, result.figures)
        # Kept current as cases finish, in the table's order.
        write_summary(out_dir / "paper_summary.json", [finished[c.id] for c in cases if c.id in finished])

    with dask_client(cluster or ClusterOptions(), max_workers=len(cases)) as client:
        run_cases(client, cases, keep_dir=out_dir, plots=False, progress=progress, desc="paper", on_result=on_result)
    for initial_error in (False, True):
        curves = []
        for case, (case_error, gamma) in zip(cases, SETTINGS):
            result_csv = out_dir / case.folder_name / "result.csv"
            if case_error == initial_error and result_csv.is_file():
                result = read_result(result_csv)
                curves.append((result["time"], result, f"Gamma = {gamma:g} I"))
        file_name, title = FIGURES[initial_error]
        plot_error_panels(curves, out_dir / file_name, f"{title} (helix, six thrusters, 50 % model)")
    return [finished[case.id] for case in cases]
