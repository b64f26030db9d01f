"""Figures of a Solution: profiles at several times and x-t maps of every field."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from continuum.cases.solution import Solution  # noqa: E402
from granflow_io import save_figure  # noqa: E402

UNITS = {"h": "m", "u": "m/s", "U": "m/s", "b": "m", "eta": "m", "z_b": "m", "C": "-"}


def plot_evolution(solution: Solution, out_dir: str | Path, title: str = "") -> list[Path]:
    out = Path(out_dir)
    names = list(solution.fields)
    written = []
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 2.0 * len(names)), sharex=True)
    axes = np.atleast_1d(axes)
    picks = np.unique(np.linspace(0, len(solution.t) - 1, min(6, len(solution.t))).astype(int))
    colours = plt.cm.viridis(np.linspace(0, 1, len(picks)))
    for ax, name in zip(axes, names):
        for c, k in zip(colours, picks):
            ax.plot(solution.x, solution.fields[name][k], color=c, lw=1, label=f"t = {solution.t[k]:.3g} s")
        ax.set_ylabel(f"{name} [{UNITS.get(name, '')}]")
    axes[0].legend(fontsize=7, ncol=3)
    axes[0].set_title(title or solution.scheme)
    axes[-1].set_xlabel("x [m]")
    path = out / "evolution.png"
    written.append(_save(fig, path))

    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.2), sharey=True)
    axes = np.atleast_1d(axes)
    for ax, name in zip(axes, names):
        m = ax.pcolormesh(solution.x, solution.t, solution.fields[name], shading="auto")
        fig.colorbar(m, ax=ax)
        ax.set_title(f"{name} [{UNITS.get(name, '')}]")
        ax.set_xlabel("x [m]")
    axes[0].set_ylabel("t [s]")
    written.append(_save(fig, out / "xt_maps.png"))
    return written


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path
