"""The sweep's figures: the final-third RMS position error against each grid axis, one line
per value of the other axes (over random draws: the median, with the range shaded); and, for
random draws, the error against each drawn value and its distribution. Failed cases are left
out (cases.csv has them)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .results import finite

FIGURE = "rms_position_error_final_third_m"
Y_LABEL = "RMS position error, final third (m)"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def _short(key: str) -> str:
    return key.rsplit(".", 1)[-1]


def _label(point: Sequence[tuple[str, Any]]) -> str:
    return ", ".join(f"{_short(key)} = {_text(value)}" for key, value in point) or "all cases"


def _log_if_positive(ax, values: Sequence[float]) -> None:
    if values and min(values) > 0:
        ax.set_yscale("log")


def plot_grid_axis(rows: list[dict[str, Any]], axis: str, axis_values: Sequence[Any], others: Sequence[str],
                   path: Path) -> Path:
    plt = _pyplot()
    numeric = all(finite(v) for v in axis_values)
    positions = {_text(v): (float(v) if numeric else float(i)) for i, v in enumerate(axis_values)}
    lines: dict[str, dict[float, list[float]]] = {}
    for row in rows:
        if row.get("complete") is not True or not finite(row.get(FIGURE)) or _text(row[axis]) not in positions:
            continue  # failed, or a row of an earlier version of the sweep file
        label = _label([(key, row[key]) for key in others])
        lines.setdefault(label, {}).setdefault(positions[_text(row[axis])], []).append(row[FIGURE])
    fig, ax = plt.subplots(figsize=(8, 5))
    shown: list[float] = []
    for label, points in lines.items():
        xs = sorted(points)
        samples = [np.array(points[x]) for x in xs]
        median = [float(np.median(s)) for s in samples]
        ax.plot(xs, median, marker="o", label=label)
        if any(len(s) > 1 for s in samples):
            ax.fill_between(xs, [s.min() for s in samples], [s.max() for s in samples], alpha=0.2)
        shown += [float(s.min()) for s in samples]
    if not numeric:
        ax.set_xticks(sorted(positions.values()), [_text(v) for v in axis_values], rotation=15, fontsize=8)
    _log_if_positive(ax, shown)
    ax.set_xlabel(axis)
    ax.set_ylabel(Y_LABEL)
    ax.set_title(f"final-third RMS error against {axis}")
    ax.grid(True, which="both", alpha=0.3)
    if lines:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_random(rows: list[dict[str, Any]], random_keys: Sequence[str], grid_keys: Sequence[str], path: Path) -> Path:
    """One panel per random key (the error against the drawn value), and the error's
    distribution over the draws, one histogram per grid point."""
    plt = _pyplot()
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        if row.get("complete") is True and finite(row.get(FIGURE)):
            groups.setdefault(_label([(key, row[key]) for key in grid_keys]), []).append(row)
    panels = len(random_keys) + 1
    fig, axes = plt.subplots(1, panels, figsize=(max(10, 5 * panels), 5), squeeze=False)
    errors = [row[FIGURE] for group in groups.values() for row in group]
    for ax, key in zip(axes[0], random_keys):
        for label, group in groups.items():
            ax.scatter([row[key] for row in group], [row[FIGURE] for row in group], s=14, label=label)
        _log_if_positive(ax, errors)
        ax.set_xlabel(key)
        ax.set_ylabel(Y_LABEL)
        ax.grid(True, which="both", alpha=0.3)
    ax = axes[0][-1]
    if errors:
        # Log bins when the errors span more than a decade, linear ones otherwise.
        wide = min(errors) > 0 and max(errors) > 10 * min(errors)
        count = int(np.clip(2 * math.sqrt(len(errors) / max(1, len(groups))), 5, 20))
        spacing = np.geomspace if wide else np.linspace  # one set of edges for every histogram
        bins = spacing(min(errors), max(errors), count + 1) if max(errors) > min(errors) else count
        for label, group in groups.items():
            ax.hist([row[FIGURE] for row in group], bins=bins, histtype="step", linewidth=1.5, label=label)
        if wide:
            ax.set_xscale("log")
    ax.set_xlabel(Y_LABEL)
    ax.set_ylabel("cases")
    ax.set_title("distribution over the random draws")
    if groups:  # one legend for all panels, under them: the labels can be long
        handles, labels = ax.get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=min(2, len(labels)), fontsize=8)
    fig.tight_layout(rect=(0, min(0.5, 0.05 * math.ceil(len(groups) / 2)), 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_sweep(rows: list[dict[str, Any]], grid: Sequence[tuple[str, Sequence[Any]]], random_keys: Sequence[str],
               out_dir: Path) -> list[Path]:
    """Every figure of the sweep into out_dir; `grid` is (key, values) per axis."""
    if not any(row.get("complete") is True for row in rows):
        return []
    paths = []
    # A one-value axis is a fixed setting: no plot of its own, and not in the lines' labels.
    keys = [key for key, values in grid if len(values) > 1]
    for key, values in grid:
        if len(values) < 2:
            continue
        others = [k for k in keys if k != key]
        paths.append(plot_grid_axis(rows, key, values, others, out_dir / f"rms_vs_{key}.png"))
    if random_keys:
        paths.append(plot_random(rows, random_keys, keys, out_dir / "random_draws.png"))
    return paths
