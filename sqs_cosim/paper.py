"""The paper's experiment (Kumar, Dasgupta & Kumar 2008, Sec. 6, Figs. 5 and 6): the helix
with the six-thruster configuration, Gamma in {0, 2e3 I, 5e3 I}, from zero initial error
(Fig. 5) and from a nonzero one (Fig. 6). The initial error is our choice (the text we have
does not give it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .cosim.summary import write_summary
from .experiment import Experiment
from .plots import plot_error_panels, read_result
from .tracking_run import run_in_process

GAMMAS = (0.0, 2e3, 5e3)
PAPER_LAYOUT = "six"
# Our choice: 0.5 m in each position, 0.1 / 0.15 / 0.2 rad in roll, pitch, yaw (|dp| = 0.87 m).
PAPER_INITIAL_ERROR = (0.5, 0.5, 0.5, 0.1, 0.15, 0.2)
FIGURES = {False: ("fig5.png", "Fig. 5: zero initial error"), True: ("fig6.png", "Fig. 6: nonzero initial error")}


def case_name(gamma: float, initial_error: bool) -> str:
    return f"gamma_{gamma:g}_{'initial_error' if initial_error else 'zero_error'}"


def run_paper(base: Experiment, out_dir: Path, progress: bool = True) -> list[dict[str, Any]]:
    """Run the six cases into out_dir/<case>/, draw fig5.png and fig6.png, write
    paper_summary.json; return the cases (Gamma, initial_error, and the summary keys)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cases: list[dict[str, Any]] = []
    for initial_error in (False, True):
        curves = []
        for gamma in GAMMAS:
            experiment = base.with_changes(
                initial_error=np.array(PAPER_INITIAL_ERROR if initial_error else (0.0,) * 6),
                controller={"adaptation_gain": gamma, "layout": PAPER_LAYOUT},
            )
            case_dir = out_dir / case_name(gamma, initial_error)
            summary = run_in_process(experiment, case_dir, plots=False, progress=progress)
            cases.append({**summary, "Gamma": gamma, "initial_error": initial_error})
            write_summary(out_dir / "paper_summary.json", cases)  # kept current as cases finish
            result = read_result(case_dir / "result.csv")
            curves.append((result["time_s"], result, f"Gamma = {gamma:g} I"))
        file_name, title = FIGURES[initial_error]
        plot_error_panels(curves, out_dir / file_name, f"{title} (helix, six thrusters, 50 % model)")
    return cases
