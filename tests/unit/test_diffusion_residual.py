"""DiffusionResidual on synthetic windows: shapes, fitting beats the zero model, checkpoints, sampler switch."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from swarmrt.residual.diffusion import DiffusionConfig, DiffusionResidual, config_from_dict  # noqa: E402
from swarmrt.residual.learned import ResidualWindows, load_residual, save_residual  # noqa: E402

H, T, DT, M, G = 10, 8, 0.05, 1.0, 9.81


def synthetic_windows(n_tracks: int = 6, ticks: int = 300, seed: int = 0) -> ResidualWindows:
    """Point mass with drag + OU wind: Delta = 0.6 v + w (w OU, 0.3 N), u a random PD force; windows (H, T)."""
    rng = np.random.default_rng(seed)
    hist, plan, target = [], [], []
    for _ in range(n_tracks):
        p, v, w = rng.normal(0, 5, 3), rng.normal(0, 2, 3), np.zeros(3)
        goal = rng.normal(0, 10, 3)
        rows = []
        for _ in range(ticks):
            u = np.clip(0.8 * (goal - p) - 1.2 * v, -4, 4) + M * np.array([0, 0, G])
            w = w - 0.5 * w * DT + 0.3 * np.sqrt(DT) * rng.normal(size=3)
            delta = 0.6 * v + w
            a = (u - delta) / M - np.array([0, 0, G])
            rows.append(np.concatenate([p, v, a, u, delta]))
            p, v = p + v * DT, v + a * DT
            if rng.random() < 0.02:
                goal = rng.normal(0, 10, 3)
        f = np.asarray(rows)
        for t in range(H, ticks - T + 1, 2):
            hist.append(f[t - H : t])
            plan.append(f[t : t + T, :6])
            target.append(f[t : t + T, 12:15])
    return ResidualWindows(
        np.asarray(hist), np.asarray(plan), np.asarray(target), np.array(["syn"] * len(hist))
    )


SMALL = {"steps": 300, "batch": 64, "width": 16, "lr": 2e-3, "val_every": 150, "val_max": 200, "samples": 4}


@pytest.fixture(scope="module")
def fitted():
    w = synthetic_windows()
    idx = np.random.default_rng(1).permutation(len(w))
    train, val = w.subset(idx[:-200]), w.subset(idx[-200:])
    m = DiffusionResidual(DiffusionConfig(**SMALL))
    metrics = m.fit(train, val, progress=False)
    return m, metrics, val


def test_unfitted_and_bad_input():
    m = DiffusionResidual(DiffusionConfig(width=8))
    with pytest.raises(RuntimeError, match="not fitted"):
        m.forecast(np.zeros((1, H, 15)), np.zeros((1, T, 6)))
    with pytest.raises(ValueError, match="sampler"):
        DiffusionConfig(sampler="euler")
    with pytest.raises(ValueError, match="widht: Extra inputs are not permitted"):
        config_from_dict({"widht": 3})


def test_fit_beats_zero_and_forecast_shapes(fitted):
    m, metrics, val = fitted
    assert np.isfinite(metrics["train_loss"]) and metrics["train_loss"] < 1.0
    assert metrics["val_rmse"] < 0.7 * metrics["val_rmse_zero"], metrics
    mean, std = m.forecast(val.hist[:5], val.plan[:5])
    assert mean.shape == std.shape == (5, T, 3)
    assert np.all(std >= 0) and np.any(std > 0)
    with pytest.raises(ValueError, match="hist"):
        m.forecast(val.hist[:5, :3], val.plan[:5])
    bad = val.plan[:5].copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        m.forecast(val.hist[:5], bad)


def test_condition_uses_only_plan_row0(fitted):
    m, _, val = fitted
    plan = val.plan[:4].copy()
    m.generator.manual_seed(5)
    a = m.forecast(val.hist[:4], plan)[0]
    plan[:, 1:] += 100.0
    m.generator.manual_seed(5)
    assert np.allclose(a, m.forecast(val.hist[:4], plan)[0])


def test_checkpoint_round_trip_and_sampler_switch(fitted, tmp_path):
    m, metrics, val = fitted
    path = tmp_path / "diffusion.pt"
    save_residual(path, m, "hash", metrics)
    m2, ckpt = load_residual(path, {"diffusion": DiffusionResidual})
    assert ckpt["model"] == "diffusion" and ckpt["config"]["width"] == 16
    m.generator.manual_seed(m.cfg.seed)
    a = m.forecast(val.hist[:3], val.plan[:3])
    b = m2.forecast(val.hist[:3], val.plan[:3])
    assert np.allclose(a[0], b[0], atol=1e-5) and np.allclose(a[1], b[1], atol=1e-5)
    m2.set_sampling("ddpm", samples=2)
    mean, std = m2.forecast(val.hist[:3], val.plan[:3])
    assert mean.shape == (3, T, 3) and np.all(np.isfinite(mean))
    with pytest.raises(ValueError):
        m2.set_sampling("euler")


def test_traced_sampling_matches_eager():
    """The run-time traced U-Net gives the eager model's forecasts (same noise), and refits drop the cache."""
    w = synthetic_windows(n_tracks=1, ticks=120)
    m = DiffusionResidual(DiffusionConfig(**{**SMALL, "steps": 20, "val_every": 20}))
    m.fit(w, None, progress=False)
    for b in (1, 5):
        m.fast = False
        m.generator.manual_seed(3)
        eager = m.forecast(w.hist[:b], w.plan[:b])
        m.fast = True
        m.generator.manual_seed(3)
        fast = m.forecast(w.hist[:b], w.plan[:b])
        assert np.allclose(eager[0], fast[0], atol=1e-5) and np.allclose(eager[1], fast[1], atol=1e-5)
    assert m._traced
    m.fit(w, None, progress=False)
    assert not m._traced  # traced copies froze the old weights
