"""Tests for swarmrt.plots: every figure writes a non-empty PNG atomically."""

from __future__ import annotations

import numpy as np
import pytest

from swarmrt import plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def run():
    k, m = 60, 3
    t = 0.05 * np.arange(k)
    ang = 2 * np.pi * np.arange(m) / m
    ref = np.zeros((k, m, 3))
    ref[..., 0] = 4.0 * t[:, None] + 0.7 * np.cos(ang)[None]
    ref[..., 1] = 0.7 * np.sin(ang)[None]
    ref[..., 2] = 2.0 + 0.2 * t[:, None]
    pos = ref + 0.05 * np.random.default_rng(0).standard_normal(ref.shape)
    d = 0.7 * np.sqrt(3)
    d_ref = np.full((m, m), d)
    np.fill_diagonal(d_ref, 0.0)
    return t, pos, ref, d_ref


def _is_png(path) -> bool:
    data = path.read_bytes()
    return len(data) > 1000 and data[:8] == PNG_MAGIC


def test_trajectories_3d(tmp_path, run):
    _t, pos, ref, _ = run
    out = plots.plot_trajectories_3d(pos, ref, tmp_path / "traj.png")
    assert out == tmp_path / "traj.png" and _is_png(out)
    assert plots.plot_trajectories_3d(pos, None, tmp_path / "noref.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["noref.png", "traj.png"]


def test_distances(tmp_path, run):
    t, pos, _, d_ref = run
    assert _is_png(plots.plot_distances(t, pos, [(0, 1), (0, 2), (1, 2)], d_ref, 0.5, tmp_path / "d.png"))
    assert _is_png(plots.plot_distances(t, pos, None, None, None, tmp_path / "d2.png"))


def test_tracking(tmp_path, run):
    t, pos, ref, _ = run
    assert _is_png(plots.plot_tracking(t, pos, ref, tmp_path / "tr.png"))


def test_horizon_sweep(tmp_path):
    out = plots.plot_horizon_sweep(
        [4, 8, 16, 32, 64],
        [0.3, 0.12, 0.1, 0.09, 0.09],
        [0.2, 0.4, 1.1, 3.0, 9.0],
        tmp_path / "sweep.png",
        realtime_ms=50,
    )
    assert _is_png(out)


def test_suffix_picks_format(tmp_path, run):
    t, pos, ref, _ = run
    out = plots.plot_tracking(t, pos, ref, tmp_path / "tr.svg")
    assert out.read_bytes().lstrip().startswith((b"<?xml", b"<svg"))


def test_no_global_backend_change(tmp_path, run):
    import matplotlib

    before = matplotlib.get_backend()
    t, pos, ref, _ = run
    plots.plot_tracking(t, pos, ref, tmp_path / "tr.png")
    assert matplotlib.get_backend() == before
