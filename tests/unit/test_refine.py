"""swarmrt.predictor.refine: shapes, absent agents, checkpoint round trip, sampler switch, bad input."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from swarmrt.predictor.model import LearnedPredictor, PredictorConfig, save_checkpoint  # noqa: E402
from swarmrt.predictor.refine import (  # noqa: E402
    Refiner,
    RefinerConfig,
    load_refiner,
    save_refiner,
)


@pytest.fixture
def refiner(tmp_path):
    torch.manual_seed(0)
    pred = LearnedPredictor(PredictorConfig(width=16, key_width=8, epochs=1), rate_hz=10.0).eval()
    ppath = save_checkpoint(tmp_path / "pred.pt", pred, pred.cfg)
    ref = Refiner(pred, RefinerConfig(width=8, samples=2), res_std=np.array([0.1, 0.2, 0.3]))
    return ref, ppath


def scene(B=2, A=3, seed=0):
    rng = np.random.default_rng(seed)
    past = np.cumsum(rng.normal(0, 0.3, (B, A, 8, 3)), axis=2) + rng.normal(0, 5, (B, A, 1, 3))
    mask = np.ones((B, A), bool)
    mask[1, 2] = False
    past[1, 2] = np.nan
    return past, mask


def test_predict_shapes_and_absent_agents(refiner):
    ref, _ = refiner
    past, mask = scene()
    out = ref.predict(past, mask, 10.0)
    assert out.shape == (2, 3, 12, 3)
    assert np.isnan(out[1, 2]).all() and np.isfinite(out[mask]).all()
    coarse = ref.predictor.predict(past, mask, 10.0)
    assert not np.allclose(out[mask], coarse[mask])  # the (untrained) correction is applied
    assert ref.name == "ours-ddim" and ref.params_m > 0 and ref.rate == 10.0


def test_bad_input(refiner):
    ref, _ = refiner
    past, mask = scene()
    with pytest.raises(ValueError, match="past must have shape"):
        ref.predict(past[:, :, :5], mask, 10.0)
    bad = past.copy()
    bad[0, 0, 3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        ref.predict(bad, mask, 10.0)
    with pytest.raises(ValueError, match="Hz"):
        ref.predict(past, mask, 2.5)


def test_round_trip_and_sampler(refiner, tmp_path):
    ref, ppath = refiner
    from swarmrt.predictor.model import load_checkpoint

    _, pckpt = load_checkpoint(ppath)
    path = save_refiner(tmp_path / "ref.pt", ref, pckpt, ppath, "h", {"val_ade_ddim": 0.1})
    raw = torch.load(path, weights_only=True)
    assert (
        raw["kind"] == "refiner"
        and raw["extra"]["predictor_sha256"]
        and raw["provenance"]["data_hash"] == "h"
    )
    assert raw["extra"]["predictor"]["kind"] == "predictor"
    past, mask = scene()
    ref.generator.manual_seed(ref.cfg.seed)
    a = ref.predict(past, mask, 10.0)
    r2 = load_refiner(path)
    b = r2.predict(past, mask, 10.0)
    assert np.allclose(a[mask], b[mask], atol=1e-5)
    r3 = load_refiner(path, sampler="ddpm")
    assert r3.name == "ours-ddpm" and r3.predict(past, mask, 10.0).shape == (2, 3, 12, 3)
    with pytest.raises(ValueError, match="sampler"):
        load_refiner(path, sampler="euler")
    with pytest.raises(ValueError, match="holds a predictor checkpoint, expected a refiner checkpoint"):
        load_refiner(ppath)
    with pytest.raises(FileNotFoundError):
        load_refiner(tmp_path / "missing.pt")
