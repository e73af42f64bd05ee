"""Plots of trajectories (matplotlib, no display needed)."""

from __future__ import annotations

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_trajectory(runs, path=None, title: str = "crane3d"):
    """Positions, rope angles and controls against time.

    runs: a SimulationResult, or a dict {label: SimulationResult} to overlay several.
    Uses the dense output (t_eval, x_eval) when present. Returns the figure; saves it as
    PNG when path is given."""
    plt = _pyplot()
    if not isinstance(runs, dict):
        runs = {"": runs}
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for i, (label, r) in enumerate(runs.items()):
        t, x = (r.t_eval, r.x_eval) if len(r.t_eval) else (r.t, r.x)
        color = f"C{i}"
        pre = f"{label}: " if label else ""
        axes[0].plot(t, x[:, 0], color=color, label=f"{pre}x_M")
        axes[0].plot(t, x[:, 1], color=color, ls="--", label=f"{pre}y_M")
        axes[1].plot(t, np.degrees(x[:, 2]), color=color, label=f"{pre}alpha_x")
        axes[1].plot(t, np.degrees(x[:, 3]), color=color, ls="--", label=f"{pre}alpha_y")
        u = np.vstack([r.U, r.U[-1:]])
        axes[2].step(r.t, u[:, 0], where="post", color=color, label=f"{pre}u_x")
        axes[2].step(r.t, u[:, 1], where="post", color=color, ls="--", label=f"{pre}u_y")
    axes[0].set_ylabel("cart position [m]")
    axes[1].set_ylabel("rope angle [deg]")
    axes[2].set_ylabel("control")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
