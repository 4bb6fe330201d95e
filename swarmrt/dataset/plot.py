"""Paper Fig. 4 for one scenario: the 3-D trajectories of the UAVs coloured by time, plus front (x-z), top
(x-y) and side (y-z) projections."""

from __future__ import annotations

from pathlib import Path

from swarmrt.dataformat import Frames


def plot_scenario(frames: Frames, path: str | Path) -> Path:
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    from swarmrt.plots import save_figure

    pos, t = frames.pos, frames.t
    fig = Figure(figsize=(11.0, 8.0))
    norm = (t - t[0]) / max(t[-1] - t[0], 1e-9)
    cmap = colormaps["viridis"]
    markers = ("o", "s", "^", "D", "v", "P")
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    views = [
        (fig.add_subplot(2, 2, 2), 0, 2, "front (x-z)"),
        (fig.add_subplot(2, 2, 3), 0, 1, "top (x-y)"),
        (fig.add_subplot(2, 2, 4), 1, 2, "side (y-z)"),
    ]
    names = "xyz"
    for i in range(pos.shape[1]):
        m = markers[i % len(markers)]
        ax3.scatter(pos[:, i, 0], pos[:, i, 1], pos[:, i, 2], c=cmap(norm), s=2, marker=m)
        ax3.plot([], [], ls="", marker=m, color="0.3", label=f"UAV {i}")
        for ax, a, b, _ in views:
            ax.scatter(pos[:, i, a], pos[:, i, b], c=cmap(norm), s=2, marker=m)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title(f"{frames.scenario}: {len(t)} frames, {t[-1] - t[0]:.0f} s (colour = time)")
    ax3.legend(loc="upper left", fontsize=8)
    for ax, a, b, title in views:
        ax.set_xlabel(f"{names[a]} [m]")
        ax.set_ylabel(f"{names[b]} [m]")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        if title.startswith("top"):
            ax.set_aspect("equal", adjustable="datalim")
    fig.tight_layout()
    return save_figure(fig, path)
