"""gp / dnn / gpt residual baselines: fit a synthetic residual better than zero, checkpoint round trip, bad input."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("sklearn")

from swarmrt.residual import make_residual, residual_class  # noqa: E402
from swarmrt.residual.data import concat_windows, forecast_windows, rmse, windows_from_arrays  # noqa: E402
from swarmrt.residual.learned import load_residual, save_residual  # noqa: E402

H, T = 4, 3
TINY = {
    "gp": {"n_points": 60, "n_restarts": 0},
    "dnn": {"hidden": (32, 32), "epochs": 15, "batch": 128},
    "gpt": {
        "d_model": 16,
        "n_heads": 2,
        "n_layers": 1,
        "dropout": 0.0,
        "max_steps": 250,
        "batch": 64,
        "lr": 3e-3,
    },
}


def flight(K, seed):
    """One UAV under Delta = 0.4 v + (0.2, -0.3, 0.5) + noise, with a smoothly varying velocity command."""
    rng = np.random.default_rng(seed)
    dt, g = 0.05, np.array([0.0, 0.0, -9.81])
    pos, vel, force, delta = (np.zeros((K, 1, 3)) for _ in range(4))
    target_v = np.cumsum(rng.normal(scale=0.3, size=(K, 3)), axis=0)
    target_v = 3.0 * np.tanh(target_v / 3.0)
    for k in range(K):
        delta[k, 0] = 0.4 * vel[k, 0] + np.array([0.2, -0.3, 0.5]) + rng.normal(scale=0.02, size=3)
        force[k, 0] = 2.0 * (target_v[k] - vel[k, 0]) - g + delta[k, 0] * 0.5
        if k + 1 < K:
            a = force[k, 0] - delta[k, 0] + g
            vel[k + 1, 0], pos[k + 1, 0] = vel[k, 0] + a * dt, pos[k, 0] + vel[k, 0] * dt + 0.5 * a * dt**2
    return windows_from_arrays(pos, vel, force, delta, dt, 1.0, 9.81, H, T, source=f"s{seed}")


@pytest.fixture(scope="module")
def data():
    train = concat_windows([flight(300, s) for s in range(3)], H, T)
    return train, flight(200, 10)


@pytest.fixture(scope="module")
def fitted(data):
    import torch

    torch.set_num_threads(1)
    out = {}
    for name, over in TINY.items():
        cls = residual_class(name)
        model = cls(cls.Config(history=H, horizon=T, **over))
        metrics = model.fit(data[0], data[1], progress=False)
        out[name] = (model, metrics)
    return out


@pytest.mark.parametrize("name", list(TINY))
def test_fits_synthetic_residual_better_than_zero(fitted, data, name):
    model, metrics = fitted[name]
    val = data[1]
    mean, std = forecast_windows(model, val)
    assert mean.shape == std.shape == val.target.shape
    zero = rmse(np.zeros_like(val.target), val.target)["rmse"]
    got = rmse(mean, val.target)["rmse"]
    assert got < 0.35 * zero, (name, got, zero)
    assert metrics["val"]["rmse"] == pytest.approx(got)
    if name == "gp":
        assert (std > 0).all()
    else:
        assert not std.any()


@pytest.mark.parametrize("name", list(TINY))
def test_checkpoint_round_trip(fitted, data, name, tmp_path):
    model, metrics = fitted[name]
    path = tmp_path / f"{name}.pt"
    save_residual(path, model, "hash123", {"val": metrics["val"]})
    back = make_residual(name, path)
    assert type(back) is type(model) and (back.history, back.horizon) == (H, T)
    val = data[1]
    m0, s0 = model.forecast(val.hist, val.plan)
    m1, s1 = back.forecast(val.hist, val.plan)
    np.testing.assert_array_equal(m0, m1)
    np.testing.assert_array_equal(s0, s1)
    from swarmrt.residual import registry

    _, raw = load_residual(path, registry)
    assert raw["kind"] == "residual" and raw["model"] == name and raw["provenance"]["data_hash"] == "hash123"
    other = "dnn" if name != "dnn" else "gp"
    with pytest.raises(ValueError, match="agent.residual_ckpt"):
        make_residual(other, path)


def test_gp_numpy_posterior_matches_sklearn(fitted, data):
    model, _ = fitted["gp"]
    val = data[1]
    mean, std = model.forecast(val.hist[:20], val.plan[:20])
    x = model._inputs(val.plan[:20])
    n = model.normalizer
    for axis, gp in enumerate(model.sklearn_gps):
        m, s = gp.predict(x, return_std=True)
        np.testing.assert_allclose(
            mean[..., axis].ravel(), m * n.target_std[axis] + n.target_mean[axis], atol=1e-8
        )
        np.testing.assert_allclose(std[..., axis].ravel(), s * n.target_std[axis], atol=1e-6)


@pytest.mark.parametrize("name", list(TINY))
def test_bad_condition_raises(fitted, data, name):
    model, _ = fitted[name]
    val = data[1]
    with pytest.raises(ValueError):
        model.forecast(val.hist[:2, :-1], val.plan[:2])
    with pytest.raises(ValueError):
        model.forecast(val.hist[:2], val.plan[:2, :, :3])
    with pytest.raises(ValueError):
        model.forecast(val.hist[:2], val.plan[:3])
    bad = val.plan[:2].copy()
    bad[0, 0, 4] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        model.forecast(val.hist[:2], bad)


def test_unfitted_and_bad_config():
    cls = residual_class("dnn")
    with pytest.raises(RuntimeError):
        cls(cls.Config(history=H, horizon=T)).forecast(np.zeros((1, H, 15)), np.zeros((1, T, 6)))
    with pytest.raises(ValueError):
        cls.Config(history=0)
    with pytest.raises(ValueError):
        residual_class("gp").Config(select="median")
    with pytest.raises(ValueError):
        residual_class("gpt").Config(d_model=15, n_heads=2)


def test_train_cli_writes_checkpoint_and_names_bad_keys(tmp_path, capsys):
    from swarmrt.dataset import generate as gen
    from swarmrt.residual.train import main

    gen.generate(tmp_path / "ds", seed=2, scenarios=["L1-Indoor"], jobs=1, max_frames=60)
    out = tmp_path / "gp.pt"
    rc = main(["--model", "gp", "--data", str(tmp_path / "ds"), "--out", str(out), "--history", "2",
               "--horizon", "3", "--set", "n_points=20", "--set", "n_restarts=0", "--no-progress"])  # fmt: skip
    assert rc == 0 and out.is_file()
    text = capsys.readouterr().out
    assert "val RMSE" in text and "zero" in text and "hold_last" in text
    model = make_residual("gp", out)
    assert (model.history, model.horizon) == (2, 3)
    rc = main(["--model", "gp", "--data", str(tmp_path / "ds"), "--out", str(out), "--set", "n_pionts=20"])
    assert rc == 2 and "n_pionts" in capsys.readouterr().err
