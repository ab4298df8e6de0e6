"""PNG plots of tracking runs, drawn with matplotlib's Agg backend (no display needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

ERROR_PANELS = (("e_x", "x error (m)"), ("e_y", "y error (m)"), ("e_z", "z error (m)"),
                ("e_phi", "phi error (rad)"), ("e_theta", "theta error (rad)"), ("e_psi", "psi error (rad)"))


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def read_result(path: Path) -> dict[str, np.ndarray]:
    """result.csv as a dict of columns (empty arrays when no step was recorded)."""
    with open(path, encoding="utf-8") as handle:
        header = handle.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return {name: data[:, i] for i, name in enumerate(header)}


def plot_run(result_csv: Path, out_dir: Path, title: str) -> list[Path]:
    """tracking.png (path, depth, error, commands) and errors.png (six error panels)."""
    plt = _pyplot()
    r = read_result(result_csv)
    t = r["time"]
    paths = []

    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    ax = axes[0, 0]
    ax.plot(r["y_ref"], r["x_ref"], "k--", lw=1, label="reference")
    ax.plot(r["y"], r["x"], lw=1.2, label="vehicle")
    ax.set_xlabel("east y (m)"); ax.set_ylabel("north x (m)"); ax.set_aspect("equal", "datalim")
    ax.set_title("path seen from above"); ax.legend()
    ax = axes[0, 1]
    ax.plot(t, r["z_ref"], "k--", lw=1, label="reference"); ax.plot(t, r["z"], lw=1.2, label="vehicle")
    ax.invert_yaxis(); ax.set_xlabel("time (s)"); ax.set_ylabel("depth z (m, down)"); ax.set_title("depth")
    ax.legend()
    ax = axes[1, 0]
    position_error = np.sqrt(r["e_x"] ** 2 + r["e_y"] ** 2 + r["e_z"] ** 2)
    ax.semilogy(t, np.maximum(position_error, 1e-9))
    ax.set_xlabel("time (s)"); ax.set_ylabel("|position error| (m)"); ax.set_title("tracking error")
    ax.grid(True, which="both", alpha=0.3)
    ax = axes[1, 1]
    for k in range(1, 9):
        if np.any(r[f"thruster_cmd_{k}"] != 0.0):
            ax.plot(t, r[f"thruster_cmd_{k}"], lw=0.8, label=f"{k}")
    ax.set_ylim(-1.05, 1.05); ax.set_xlabel("time (s)"); ax.set_ylabel("command")
    ax.set_title("thruster commands"); ax.legend(ncol=4, fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    paths.append(out_dir / "tracking.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    paths.append(out_dir / "errors.png")
    plot_error_panels([(t, r, None)], paths[-1], title)
    return paths


def plot_error_panels(curves: Sequence[tuple[np.ndarray, dict[str, np.ndarray], str | None]],
                      path: Path, title: str) -> Path:
    """Six panels (error in x, y, z, phi, theta, psi against time), one curve per run."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    for ax, (column, label) in zip(axes.T.ravel(), ERROR_PANELS):
        for t, r, name in curves:
            ax.plot(t, r[column], lw=1.0, label=name)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    if any(name for _, _, name in curves):
        axes[0, 0].legend(fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
