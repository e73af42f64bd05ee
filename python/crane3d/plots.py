"""Plots of trajectories (matplotlib, no display needed)."""

from __future__ import annotations

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


class CraneScene:
    """The 3D drawing of the crane on a matplotlib 3D axes: the bridge across the
    workspace [lo, hi]^2, the cart, the rope, the payload with its trail and the target
    (a cross at rope depth). animate_transfer draws its frames with it, and the
    Gymnasium environment (crane3d.envs) its rgb_array renderings."""

    def __init__(self, ax, lo: float, hi: float, rope: float, title: str = ""):
        self.ax, self.lo, self.hi, self.rope = ax, lo, hi, rope
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_zlim(-rope * 1.3, 0.15)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_title(title, fontsize=9)
        (self.target,) = ax.plot([], [], [], "x", color="k", ms=7)
        (self.bridge,) = ax.plot([], [], [], color="0.4", lw=3)
        (self.rope_line,) = ax.plot([], [], [], color="k", lw=1)
        (self.cart,) = ax.plot([], [], [], "s", color="C0", ms=6)
        (self.load,) = ax.plot([], [], [], "o", color="C3", ms=7)
        (self.trail,) = ax.plot([], [], [], color="C3", lw=0.8, alpha=0.5)
        self.text = ax.text2D(0.02, 0.95, "", transform=ax.transAxes, fontsize=8)

    def set_target(self, target) -> None:
        self.target.set_data_3d([target[0]], [target[1]], [-self.rope])

    def draw(self, x_cart: float, y_cart: float, load_xyz, text: str = "") -> list:
        """The cart at (x_cart, y_cart), the payload at load_xyz[-1] and its trail
        load_xyz (k, 3); returns the artists changed."""
        px, py, pz = np.asarray(load_xyz).T
        self.bridge.set_data_3d([x_cart, x_cart], [self.lo, self.hi], [0, 0])
        self.cart.set_data_3d([x_cart], [y_cart], [0])
        self.rope_line.set_data_3d([x_cart, px[-1]], [y_cart, py[-1]], [0, pz[-1]])
        self.load.set_data_3d([px[-1]], [py[-1]], [pz[-1]])
        self.trail.set_data_3d(px, py, pz)
        self.text.set_text(text)
        return [self.bridge, self.rope_line, self.cart, self.load, self.trail, self.text]


def plot_trajectory(runs, path=None, title: str = "crane3d", u_unit: str = "[N]"):
    """Positions, rope angles and controls against time.

    runs: a SimulationResult, or a dict {label: SimulationResult} to overlay several.
    u_unit: the controls' axis unit, "[N]" for forces, "[1]" for actuator signals.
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
    axes[2].set_ylabel(f"control u {u_unit}")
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


def animate_transfer(results: dict, crane, path, fps: int = 10, duration=None, dpi=None):
    """A 3D animation of the crane for each result (side by side): bridge, cart, rope and
    payload, with the payload's trail. GIF through Pillow (or MP4 when the path ends in
    .mp4 and ffmpeg is present). results: {label: TransferResult}; fps frames per second
    of simulated time, duration [s] (default: the shortest run), dpi of the frames
    (default: matplotlib's)."""
    plt = _pyplot()
    from matplotlib import animation

    labels = list(results)
    runs = [results[k] for k in labels]
    # one time axis: the move, then the free settling window
    tracks = []
    for r in runs:
        t = np.concatenate([r.run.t_eval, r.settle.t_eval[1:]])
        x = np.vstack([r.run.x_eval, r.settle.x_eval[1:]])
        tracks.append((t, x, crane.payload_position(x)))
    t_end = min(tr[0][-1] for tr in tracks) if duration is None else duration
    frames = np.arange(0.0, t_end, 1.0 / fps)
    rope = crane.params.rope_length
    lo = min(min(x[:, 0].min(), x[:, 1].min()) for _, x, _ in tracks) - 0.3
    hi = max(max(x[:, 0].max(), x[:, 1].max()) for _, x, _ in tracks) + 0.3
    fig = plt.figure(figsize=(4.2 * len(runs), 4.4))
    scenes = [
        CraneScene(fig.add_subplot(1, len(runs), i + 1, projection="3d"), lo, hi, rope, label)
        for i, label in enumerate(labels)
    ]
    for scene, r in zip(scenes, runs):
        scene.set_target(r.target)

    def draw(tf):
        out = []
        for (t, x, load_xyz), scene in zip(tracks, scenes):
            k = min(np.searchsorted(t, tf), len(t) - 1)
            out += scene.draw(x[k, 0], x[k, 1], load_xyz[: k + 1], f"t = {tf:4.1f} s")
        return out

    anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
    path = str(path)
    if path.endswith(".mp4") and animation.writers.is_available("ffmpeg"):
        anim.save(path, writer=animation.FFMpegWriter(fps=fps), dpi=dpi)
    else:
        anim.save(path, writer=animation.PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)
    return path


def plot_identification(result, path=None, title: str = "crane3d identify"):
    """Measured against fitted outputs (left) and the residuals (right), one row per
    output; angles in degrees, positions in millimetres for the residuals. result: an
    IdentificationResult. Returns the figure; saves it as PNG when path is given."""
    plt = _pyplot()
    data = result.data
    m = len(data.outputs)
    fig, axes = plt.subplots(m, 2, figsize=(11, 1.9 * m + 1), sharex=True, squeeze=False)
    for j, name in enumerate(data.outputs):
        angle = name.startswith("beta")
        scale, unit = (np.degrees(1.0), "deg") if angle else (1.0, "m")
        rscale, runit = (np.degrees(1.0), "deg") if angle else (1e3, "mm")
        if name.endswith("dot_M"):
            unit, runit, rscale = "m/s", "mm/s", 1e3
        y, yf = data.y[:, j], result.y_fit[:, j]
        axes[j, 0].plot(data.t, scale * y, ".", ms=2, color="0.6", label="measured")
        axes[j, 0].plot(data.t, scale * yf, color="C0", lw=1.2, label="fitted model")
        axes[j, 0].set_ylabel(f"{name} [{unit}]")
        axes[j, 1].plot(data.t, rscale * (y - yf), ".", ms=2, color="C3")
        axes[j, 1].axhline(0.0, color="k", lw=0.6)
        rms = result.residual_rms[name] * rscale
        axes[j, 1].set_ylabel(f"residual [{runit}]")
        axes[j, 1].set_title(f"rms {rms:.3g} {runit}", fontsize=8, loc="right")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    for a in axes[-1]:
        a.set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def plot_sensitivity_curve(curve, path=None, title: str | None = None, tolerance=None):
    """Residual sway [deg] against one parameter, one line per plan (a SensitivityCurve),
    on a log scale: the sensitivity curve input shapers are compared by. `tolerance` [deg]
    draws a horizontal line. Returns the figure; saves it as PNG when path is given."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.8))
    for i, (name, sway) in enumerate(curve.residual_sway.items()):
        # a plan that is exact on its model leaves ~1e-8 deg there: floor the log axis
        ax.semilogy(curve.values, np.maximum(sway, 1e-4), color=f"C{i}", label=name)
    if tolerance is not None:
        ax.axhline(tolerance, color="k", ls=":", lw=1, label=f"{tolerance:g} deg")
    from ._core import Params

    units = {f["name"]: f["unit"] for f in Params.fields()}
    unit = f" [{units[curve.param]}]" if units.get(curve.param) else ""
    ax.set_xlabel(f"{curve.param}{unit}")
    ax.set_ylabel("residual sway [deg]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"sensitivity to {curve.param}")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
