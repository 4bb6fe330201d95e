"""Residual on the observer (Neural-Fly structure): with the learned part zero it is the DOB exactly; training
targets; checkpoints load wrapped and are selected as ``<model>+dob``."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from swarmrt.residual import make_residual, registry  # noqa: E402
from swarmrt.residual.dnn import DNNConfig, DNNResidual  # noqa: E402
from swarmrt.residual.learned import ResidualWindows, load_residual, save_residual  # noqa: E402
from swarmrt.residual.observer import DOBResidual, OnObserver, observer_targets  # noqa: E402
from swarmrt.residual.train import on_observer  # noqa: E402

T, FC = 8, 1.0


def windows(n: int = 300, H: int = 30, seed: int = 0) -> ResidualWindows:
    rng = np.random.default_rng(seed)
    hist = rng.normal(size=(n, H, 15))
    hist[..., 12:15] += np.sin(np.arange(H) * 0.1)[None, :, None]
    return ResidualWindows(hist, rng.normal(size=(n, T, 6)), rng.normal(size=(n, T, 3)), np.full(n, "syn"))


@pytest.fixture(scope="module")
def dnn_on_observer():
    w = windows()
    m = DNNResidual(DNNConfig(history=1, horizon=T, hidden=(8,), epochs=1, max_steps=3, observer_hz=FC))
    m.fit(on_observer(w, 1, FC), None, progress=False)
    return m, w


def test_zero_learned_part_is_the_dob_exactly(dnn_on_observer):
    m, w = dnn_on_observer
    m.normalizer.target_std[:] = 0.0  # the learned part now outputs exactly 0 N
    m.normalizer.target_mean[:] = 0.0
    wrapped = OnObserver(m, FC)
    dob = DOBResidual(T, FC)
    assert wrapped.history == max(m.history, dob.history) == dob.history
    h = w.hist[:, -wrapped.history :]
    mean, std = wrapped.forecast(h, w.plan)
    np.testing.assert_array_equal(mean, dob.forecast(h, w.plan)[0])
    assert not std.any()


def test_targets_subtract_the_dob_and_keep_the_model_history():
    w = windows(50)
    y, tgt = observer_targets(w.hist, w.target, FC)
    np.testing.assert_allclose(tgt + y[:, None], w.target, atol=1e-12)
    np.testing.assert_array_equal(y, DOBResidual(T, FC).estimate(w.hist))
    inner = on_observer(w, 10, FC)
    assert inner.hist.shape == (50, 10, 15) and inner.target.shape == (50, T, 3)
    np.testing.assert_array_equal(inner.hist, w.hist[:, -10:])
    assert on_observer(w, 0, FC).hist.shape == (50, 0, 15)  # gp: no history rows


def test_checkpoint_loads_wrapped_and_is_named_plus_dob(dnn_on_observer, tmp_path):
    m, w = dnn_on_observer
    path = tmp_path / "dnn+dob.pt"
    save_residual(path, m, None, {})
    loaded, raw = load_residual(path, registry)
    assert isinstance(loaded, OnObserver) and raw["config"]["observer_hz"] == FC
    h = w.hist[:, -loaded.history :]
    np.testing.assert_allclose(loaded.forecast(h, w.plan)[0], OnObserver(m, FC).forecast(h, w.plan)[0])
    assert isinstance(make_residual("dnn+dob", path), OnObserver)
    with pytest.raises(ValueError, match="holds a 'dnn\\+dob' model"):
        make_residual("dnn", path)


def test_shipped_dnn_on_observer_is_at_least_the_dob_offline():
    """The shipped dnn+dob checkpoint: stored test RMSE below its DOB's (and hold's) on the same windows."""
    from swarmrt.residual import shipped_checkpoint

    path = shipped_checkpoint("dnn+dob")
    if not path.is_file():
        pytest.skip("no shipped dnn+dob.pt")
    model, raw = load_residual(path, registry)
    assert isinstance(model, OnObserver) and model.inner.history == 10
    ev = raw["metrics"]["eval"]["test"]
    assert ev["model"]["rmse"] < ev["dob"]["rmse"] < ev["hold_last"]["rmse"]
