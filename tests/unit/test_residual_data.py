"""Residual windows: shapes, the Delta convention, no window across a UAV, a gap or a split change; make_residual."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from swarmrt.dataformat import ControlLog, Dataset, Frames
from swarmrt.residual import ZeroResidual, make_residual
from swarmrt.residual.data import (
    dataset_hash,
    reference_rmse,
    rmse,
    tick_splits,
    windows_from_arrays,
    windows_from_control_log,
    windows_from_dataset,
)

DT, M_BAR, G0 = 0.05, 1.0, 9.81


def fly(K=60, M=2, seed=0):
    """Point masses under a drag-like residual Delta = 0.3 v + (0.1, -0.2, 0.4): pos, vel, force, delta (K, M, 3)."""
    rng = np.random.default_rng(seed)
    pos, vel = np.zeros((K, M, 3)), np.zeros((K, M, 3))
    force, delta = np.zeros((K, M, 3)), np.zeros((K, M, 3))
    vel[0] = rng.normal(size=(M, 3))
    g = np.array([0.0, 0.0, -G0])
    for k in range(K):
        force[k] = np.array([0.0, 0.0, M_BAR * G0]) + rng.normal(scale=0.5, size=(M, 3))
        delta[k] = 0.3 * vel[k] + np.array([0.1, -0.2, 0.4])
        if k + 1 < K:
            a = (force[k] - delta[k] + M_BAR * g) / M_BAR
            vel[k + 1] = vel[k] + a * DT
            pos[k + 1] = pos[k] + vel[k] * DT + 0.5 * a * DT**2
    return pos, vel, force, delta


def test_windows_from_arrays_shapes_and_delta_convention():
    pos, vel, force, delta = fly(K=40, M=2)
    w = windows_from_arrays(pos, vel, force, None, DT, M_BAR, G0, history=5, horizon=4)
    n_per = (40 - 1) - 5 - 4 + 1  # ticks 0..K-2 usable
    assert (
        w.hist.shape == (2 * n_per, 5, 15)
        and w.plan.shape == (2 * n_per, 4, 6)
        and w.target.shape == (2 * n_per, 4, 3)
    )
    np.testing.assert_allclose(
        w.target, windows_from_arrays(pos, vel, force, delta, DT, M_BAR, G0, 5, 4).target, atol=1e-9
    )
    # first window of UAV 0: hist rows 0..4, plan/target rows 5..8
    np.testing.assert_allclose(w.hist[0, :, :3], pos[:5, 0])
    np.testing.assert_allclose(w.hist[0, :, 6:9], (vel[1:6, 0] - vel[:5, 0]) / DT)
    np.testing.assert_allclose(w.hist[0, :, 9:12], force[:5, 0])
    np.testing.assert_allclose(w.plan[0], np.concatenate([pos[5:9, 0], vel[5:9, 0]], 1))
    np.testing.assert_allclose(w.target[0], delta[5:9, 0], atol=1e-9)
    # windows of UAV 1 come after UAV 0's and never mix them
    np.testing.assert_allclose(w.plan[n_per, 0, :3], pos[5, 1])
    # H = 0 works (per-state models)
    w0 = windows_from_arrays(pos, vel, force, delta, DT, M_BAR, G0, history=0, horizon=3, stride=2)
    assert w0.hist.shape[1:] == (0, 15) and len(w0) == 2 * len(range(0, 39 - 3 + 1, 2))


def test_windows_from_arrays_bad_input():
    pos, vel, force, delta = fly(K=10, M=1)
    with pytest.raises(ValueError):
        windows_from_arrays(pos, vel[:, :, :2], force, None, DT, M_BAR, G0, 2, 2)
    with pytest.raises(ValueError):
        windows_from_arrays(pos, vel, force, delta[:5], DT, M_BAR, G0, 2, 2)
    with pytest.raises(ValueError):
        windows_from_arrays(pos, vel, force, None, DT, M_BAR, G0, 2, 0)
    assert len(windows_from_arrays(pos, vel, force, None, DT, M_BAR, G0, 8, 8)) == 0  # too short: empty


def synthetic_log(K=40, M=3, gap_at=None):
    """A ControlLog with t = 0.05 k, rows per UAV per tick; p_x encodes (uav, k) so windows can be traced."""
    ks = [k for k in range(K) if k != gap_at]
    t, kk, uav, omega = [], [], [], []
    for k in ks:
        for i in range(M):
            t.append(0.05 * k)
            kk.append(k)
            uav.append(i)
            omega.append([1000.0 * i + k] + [0.0] * 8)
    n = len(t)
    return ControlLog(
        "S", np.array(t), np.array(kk), np.array(uav), np.array(omega), np.zeros((n, 3)), np.zeros((n, 3))
    )


def synthetic_frames(K=40):
    F = K // 2
    split = np.array(["train"] * 12 + ["val"] * 4 + ["test"] * (F - 16))
    z = np.zeros((F, 3, 3))
    return Frames("S", 0.1 * np.arange(F), z, z, z, np.zeros(F, int), np.ones(F, int), split)


def _ticks(w):
    """(uav, k) of every row of every window: hist rows then plan rows."""
    px = np.concatenate([w.hist[..., 0], w.plan[..., 0]], axis=1)
    return px // 1000, px % 1000


@pytest.mark.parametrize("gap_at", [None, 17])
def test_no_window_crosses_uav_gap_or_split(gap_at):
    log, fr = synthetic_log(gap_at=gap_at), synthetic_frames()
    lab = tick_splits(log.t, fr.t, fr.split)
    assert (lab[log.k == 23] == "train").all() and (
        lab[log.k == 24] == "val"
    ).all()  # frame 12 starts val at t=1.2
    total = 0
    for split in ("train", "val", "test"):
        w = windows_from_control_log(log, history=3, horizon=2, split=split, frames=fr)
        uav, k = _ticks(w)
        assert (uav == uav[:, :1]).all()  # one UAV per window
        assert (np.diff(k, axis=1) == 1).all()  # consecutive ticks (so no gap inside)
        assert (tick_splits(0.05 * k.ravel(), fr.t, fr.split) == split).all()
        total += len(w)
    w_all = windows_from_control_log(log, 3, 2, frames=fr)  # all splits, still cut at the changes
    assert len(w_all) == total
    assert len(windows_from_control_log(log, 3, 2)) > total  # without frames nothing is cut but the gap
    with pytest.raises(ValueError, match="frames"):
        windows_from_control_log(log, 3, 2, split="train")


def test_windows_from_generated_dataset(tmp_path):
    from swarmrt.dataset import generate as gen

    gen.generate(tmp_path, seed=1, scenarios=["L1-Indoor"], jobs=1, max_frames=60)
    ds = Dataset(tmp_path)
    c = ds.control("L1-Indoor")
    sizes = {}
    for s in ("train", "val", "test"):
        w = windows_from_dataset(tmp_path, history=4, horizon=3, split=s)
        assert w.hist.shape[1:] == (4, 15) and w.plan.shape[1:] == (3, 6) and (w.source == "L1-Indoor").all()
        sizes[s] = len(w)
        # the target is the logged Delta and Omega, u the logged values
        row = np.flatnonzero((c.uav == 0) & np.isclose(c.omega[:, 0], w.plan[0, 0, 0]))
        assert len(row) >= 1
    # 60 frames -> 42 / 9 / 9 frames -> 84 / 18 / 17 (last tick left out) ticks per UAV
    assert sizes == {"train": 3 * (84 - 6), "val": 3 * (18 - 6), "test": 3 * (17 - 6)}
    assert dataset_hash(tmp_path) == ds.manifest["content_sha256"]


def test_rmse_and_references():
    t = np.ones((4, 2, 3))
    assert rmse(np.zeros_like(t), t)["rmse"] == pytest.approx(np.sqrt(3))
    assert rmse(t, t)["rmse_axis"] == [0.0, 0.0, 0.0]
    pos, vel, force, delta = fly(K=30, M=1)
    w = windows_from_arrays(pos, vel, force, delta, DT, M_BAR, G0, 3, 4)
    ref = reference_rmse(w)
    assert set(ref) == {"zero", "hold_last"} and ref["hold_last"]["rmse"] < ref["zero"]["rmse"]


def test_make_residual_errors(tmp_path):
    z = make_residual("zero", horizon=5)
    assert isinstance(z, ZeroResidual)
    mean, std = z.forecast(np.zeros((2, 0, 15)), np.zeros((2, 5, 6)))
    assert mean.shape == std.shape == (2, 5, 3) and not mean.any()
    with pytest.raises(ValueError, match="agent.residual"):
        make_residual("nope")
    with pytest.raises(ValueError, match="agent.residual_ckpt"):
        make_residual("gp")
    with pytest.raises(FileNotFoundError, match="agent.residual_ckpt"):
        make_residual("dnn", tmp_path / "missing.pt")


def test_import_does_not_import_torch():
    code = "import sys, swarmrt.residual, swarmrt.residual.data; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)
