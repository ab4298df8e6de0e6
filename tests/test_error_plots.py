"""errors.png (and tracking.png's error panel) honest at 0 (issue #23): the CSV's zeros were
clipped to 1e-7 on a log axis that started at 1e-9. Now a symmetric-log axis, linear from 0,
draws a zero at 0, and the figure's caption says how the axis is drawn."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from sqs_cosim.plots import ERROR_AXIS_NOTE, ERROR_PANELS, LINEAR_BELOW, plot_error_panels


def test_an_error_of_zero_is_drawn_at_zero_and_the_caption_says_how(tmp_path, monkeypatch):
    saved: list[Figure] = []
    original = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: (saved.append(self), original(self, *a, **k))[1])
    t = np.linspace(0.0, 1.0, 101)
    r = {column: np.where(t < 0.5, 0.0, 1e-3 * t) for column, _ in ERROR_PANELS}  # exactly 0 for the first half
    r["e_z"] = np.zeros_like(t)  # a planar path: z's error is 0 throughout
    path = plot_error_panels([(t, r, None)], tmp_path / "errors.png", "zeros", beyond_paper_law=[])
    assert path.stat().st_size > 1000
    [figure] = saved
    assert ERROR_AXIS_NOTE in [text.get_text() for text in figure.texts]
    assert ERROR_AXIS_NOTE.startswith(f"|error| on a symmetric-log axis: linear from 0 to {LINEAR_BELOW:g}")
    panels = [ax for ax in figure.axes if ax.get_lines()]
    assert len(panels) == 6
    for ax in panels:
        assert ax.get_yscale() == "symlog" and ax.get_ylim()[0] == 0.0
        y = ax.get_lines()[0].get_ydata()
        assert y.min() == 0.0 and np.count_nonzero(y == 0.0) >= 50  # the zeros as they are, not a floor
        shown = ax.transData.transform([(0.0, 0.0)])[0][1]
        assert math.isfinite(shown) and shown == ax.transAxes.transform([(0.0, 0.0)])[0][1]  # at the axis' foot
