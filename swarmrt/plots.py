"""Run and benchmark figures, rendered off-screen and saved atomically.

Figures are built as :class:`matplotlib.figure.Figure` objects on a ``FigureCanvasAgg``; pyplot and the global
backend are never touched, so importing or calling this module does not change plotting elsewhere in the
process. Every ``plot_*`` writes ``path`` through :func:`swarmrt.fileio.atomic_open` (format from the suffix,
PNG when there is none) and returns it as a :class:`pathlib.Path`.

Shapes: ``t`` ``(K,)`` [s]; ``pos``/``ref`` ``(K, M, 3)`` [m]; ``pairs`` list of ``(i, j)``; ``d_ref`` as in
:mod:`swarmrt.metrics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from swarmrt.fileio import PathLike, atomic_open
from swarmrt.metrics import DRef, Pair, d_ref_vector, pair_distances, tracking_errors

DPI = 130


def _new_figure(figsize: tuple[float, float]) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _colors(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def save_figure(fig: Figure, path: PathLike, dpi: int = DPI) -> Path:
    """Save ``fig`` atomically to ``path`` (format from the suffix, default PNG); returns the path."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format=fmt, dpi=dpi)
    return path


def plot_trajectories_3d(pos: np.ndarray, ref: np.ndarray | None, path: PathLike) -> Path:
    """3-D trajectory of each UAV (solid), its reference (thin dotted) and its shadow on the ground
    ``z = min(0, min z)`` (dashed, faint), with start (o) and end (^) markers; z axis from the ground up."""
    pos = np.asarray(pos, dtype=float)
    ref = None if ref is None else np.asarray(ref, dtype=float)
    m = pos.shape[1]
    z_all = pos[..., 2] if ref is None else np.concatenate([pos[..., 2], ref[..., 2]])
    z0 = min(0.0, float(np.nanmin(z_all))) if np.isfinite(z_all).any() else 0.0
    z1 = float(np.nanmax(z_all)) if np.isfinite(z_all).any() else 1.0
    fig = _new_figure((7.0, 5.6))
    ax = fig.add_subplot(projection="3d")
    for i, c in enumerate(_colors(m)):
        x, y, z = pos[:, i, 0], pos[:, i, 1], pos[:, i, 2]
        ax.plot(x, y, z, color=c, lw=1.8, label=f"UAV {i}")
        ax.plot(x, y, np.full_like(z, z0), color=c, lw=1.0, ls="--", alpha=0.45)
        if ref is not None:
            ax.plot(ref[:, i, 0], ref[:, i, 1], ref[:, i, 2], color=c, lw=0.9, ls=":", alpha=0.9)
        ax.scatter([x[0]], [y[0]], [z[0]], color=c, marker="o", s=28, edgecolors="k", linewidths=0.5)
        ax.scatter([x[-1]], [y[-1]], [z[-1]], color=c, marker="^", s=40, edgecolors="k", linewidths=0.5)
    # legend-only proxies for the styles shared by all UAVs
    ax.plot([], [], color="0.3", ls=":", lw=0.9, label="reference")
    ax.plot([], [], color="0.3", ls="--", lw=1.0, alpha=0.45, label="ground projection")
    ax.scatter([], [], color="0.6", marker="o", edgecolors="k", label="start")
    ax.scatter([], [], color="0.6", marker="^", edgecolors="k", label="end")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_zlim(z0, max(z1 * 1.15, z0 + 1.0))
    ax.legend(loc="upper left", fontsize=8, ncols=2)
    return save_figure(fig, path)


def plot_distances(
    t: np.ndarray,
    pos: np.ndarray,
    pairs: Sequence[Pair] | None,
    d_ref: DRef | None,
    d_min: float | None,
    path: PathLike,
) -> Path:
    """Inter-UAV distance of each pair over time (solid), its ``d_ref`` (dashed, same colour) and the
    minimum safe separation ``d_min`` (red). ``pairs=None``: all pairs; ``d_ref``/``d_min`` may be None."""
    t = np.asarray(t, dtype=float)
    dist, pairs = pair_distances(pos, pairs)
    dref = d_ref_vector(pairs, d_ref) if d_ref is not None else np.full(len(pairs), np.nan)
    fig = _new_figure((7.5, 4.0))
    ax = fig.add_subplot()
    for p, ((i, j), c) in enumerate(zip(pairs, _colors(len(pairs)), strict=True)):
        ax.plot(t, dist[:, p], color=c, lw=1.5, label=f"d({i},{j})")
        if np.isfinite(dref[p]):
            ax.axhline(dref[p], color=c, ls="--", lw=1.0, alpha=0.8)
    if np.isfinite(dref).any():
        ax.plot([], [], color="0.3", ls="--", lw=1.0, label="d_ref")
    if d_min is not None and np.isfinite(d_min):
        ax.axhline(d_min, color="red", lw=1.4, label=f"d_min = {d_min:g} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncols=2)
    return save_figure(fig, path)


def plot_tracking(t: np.ndarray, pos: np.ndarray, ref: np.ndarray, path: PathLike) -> Path:
    """Tracking error ``||p_i - ref_i||`` [m] of each UAV over time."""
    t = np.asarray(t, dtype=float)
    err = tracking_errors(pos, ref)
    fig = _new_figure((7.5, 3.6))
    ax = fig.add_subplot()
    for i, c in enumerate(_colors(err.shape[1])):
        ax.plot(t, err[:, i], color=c, lw=1.4, label=f"UAV {i}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tracking error [m]")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_horizon_sweep(
    Ns: Sequence[int],
    track_err: Sequence[float],
    solve_ms: Sequence[float],
    path: PathLike,
    realtime_ms: float = 50.0,
) -> Path:
    """Horizon sweep (paper Fig. 6): tracking error [m] (left axis) and solve time [ms] (right axis) against
    the horizon ``N``, with a horizontal real-time limit at ``realtime_ms`` on the time axis."""
    n = np.asarray(Ns, dtype=float)
    e = np.asarray(track_err, dtype=float)
    s = np.asarray(solve_ms, dtype=float)
    fig = _new_figure((6.5, 4.0))
    ax = fig.add_subplot()
    c1, c2 = "tab:blue", "tab:orange"
    l1 = ax.plot(n, e, "o-", color=c1, label="tracking error")
    ax.set_xlabel("horizon N")
    ax.set_ylabel("tracking error [m]", color=c1)
    ax.tick_params(axis="y", colors=c1)
    ax.set_ylim(bottom=0.0)
    if 0 < n.size <= 12:
        ax.set_xticks(n)
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    l2 = ax2.plot(n, s, "s-", color=c2, label="solve time")
    l3 = [ax2.axhline(realtime_ms, color="red", ls="--", lw=1.2, label=f"real-time {realtime_ms:g} ms")]
    top = max(float(np.nanmax(s)) if np.isfinite(s).any() else 0.0, realtime_ms) * 1.15
    ax2.set_ylim(0.0, top)
    ax2.set_ylabel("solve time [ms]", color=c2)
    ax2.tick_params(axis="y", colors=c2)
    lines = l1 + l2 + l3
    fig.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="outside upper center", ncols=3)
    return save_figure(fig, path)
