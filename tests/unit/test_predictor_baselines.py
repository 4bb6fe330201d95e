"""Learned baselines behind the common interface: multimodal nets, coarse CV prior, GAN training, registry."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from swarmrt.predictor.classical import CVPredictor  # noqa: E402
from swarmrt.predictor.methods import (  # noqa: E402
    gflops,
    load_checkpoint_specs,
    n_samples,
    scene_specs,
    shipped_specs,
)
from swarmrt.predictor.model import (  # noqa: E402
    LearnedPredictor,
    PredictorConfig,
    load_checkpoint,
    save_checkpoint,
)
from swarmrt.predictor.nets import MODEL_NAMES  # noqa: E402
from swarmrt.predictor.train import masked_loss, train  # noqa: E402

RATE = 10.0
GEN = ("transformer", "cvae", "gan")


def make_windows(n=140, agents=3, seed=0, absent=0.1):
    """Constant-turn-rate tracks (12 frames of 20 in the future), some agents absent (NaN, mask False)."""
    rng = np.random.default_rng(seed)
    t = np.arange(20) / RATE
    p0 = rng.uniform(-5, 5, (n, agents, 1, 3))
    speed = rng.uniform(0.5, 3.0, (n, agents, 1))
    head = rng.uniform(0, 2 * np.pi, (n, agents, 1))
    omega = rng.choice([0.4, -0.4], (n, agents, 1))
    ang = head + omega * t
    x = speed / omega * (np.sin(ang) - np.sin(head))
    y = -speed / omega * (np.cos(ang) - np.cos(head))
    seq = p0 + np.stack([x, y, 0.2 * t + 0 * x], axis=-1)
    mask = rng.random((n, agents)) > absent
    mask[:, 0] = True
    seq[~mask] = np.nan
    return types.SimpleNamespace(past=seq[:, :, :8], future=seq[:, :, 8:], mask=mask, rate_hz=RATE)


def tiny(model, **kw):
    base = dict(model=model, width=16, key_width=8, epochs=2, batch=35, seed=0, num_threads=1, samples=5)
    base.update(kw)
    return PredictorConfig(**base)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_every_learned_model_through_the_common_interface(name):
    w = make_windows(6)
    m = LearnedPredictor(tiny(name), rate_hz=RATE)
    out = m.predict(w.past, w.mask, RATE)
    assert out.shape == (6, 3, 12, 3)
    assert np.isfinite(out[w.mask]).all() and np.isnan(out[~w.mask]).all()
    s = m.predict_samples(w.past, w.mask, RATE, 4)
    assert s.shape == (6, 3, 4, 12, 3) and np.isnan(s[~w.mask]).all()
    np.testing.assert_array_equal(s, m.predict_samples(w.past, w.mask, RATE, 4))  # seeded, reproducible
    assert m.multimodal == (name in GEN)
    if name in ("cvae", "gan"):  # latent samples differ from each other
        assert np.abs(s[:, :, 0] - s[:, :, 1])[w.mask].max() > 0
    if not m.multimodal:
        np.testing.assert_array_equal(s[:, :, 2], out)
    with pytest.raises(ValueError, match="NaN/inf"):
        bad = w.past.copy()
        bad[0, 0, 3, 1] = np.nan
        m.predict(bad, w.mask, RATE)
    with pytest.raises(ValueError, match=r"\(B, A, 8, 3\)"):
        m.predict_samples(w.past[:, :, 1:], w.mask, RATE, 2)


def test_cv_prior_is_the_coarse_forecast():
    """With the net's correction at zero the prediction is the constant-velocity extrapolation."""
    w = make_windows(5)
    m = LearnedPredictor(tiny("tcn", prior="cv"), rate_hz=RATE)
    m.fit_scale(w.past, w.future, w.mask)
    for p in m.net.out.parameters():
        torch.nn.init.zeros_(p)
    np.testing.assert_allclose(
        m.predict(w.past, w.mask, RATE)[w.mask],
        CVPredictor().predict(w.past, w.mask, RATE)[w.mask],
        atol=1e-4,
    )
    m0 = LearnedPredictor(tiny("tcn", prior="none"), rate_hz=RATE)
    for p in m0.net.out.parameters():
        torch.nn.init.zeros_(p)
    out = m0.predict(w.past, w.mask, RATE)  # no prior: zero correction = hold the last position
    np.testing.assert_allclose(out[w.mask], np.repeat(w.past[w.mask][:, -1:], 12, axis=1), atol=1e-5)
    with pytest.raises(ValueError, match="prior"):
        PredictorConfig(prior="ca")


def test_fit_scale_residual_is_smaller_than_displacement():
    w = make_windows(60, absent=0.0)
    m = LearnedPredictor(tiny("decoupled"))
    s = m.fit_scale(w.past, w.future, w.mask)
    assert (m.res_scale.numpy() < s).all()  # CV explains most of the motion on smooth turns


@pytest.mark.parametrize("name", GEN)
def test_multimodal_loss_decreases(name):
    w, v = make_windows(140, seed=1), make_windows(35, seed=2)
    m, hist = train(w, v, tiny(name, epochs=4, lr=3e-3), progress=False)
    assert hist[-1]["loss"] < hist[0]["loss"]
    assert np.isfinite([h["val_ade"] for h in hist]).all()


def test_gan_discriminator_is_trained_by_its_own_optimiser():
    w = make_windows(70, seed=3)
    torch.manual_seed(0)
    cfg = tiny("gan", epochs=1, batch=70)
    before = LearnedPredictor(cfg, rate_hz=RATE)
    d0 = [p.clone() for p in before.net.disc.parameters()]
    m, _ = train(w, None, cfg, progress=False)
    assert any(not torch.equal(a, b) for a, b in zip(d0, m.net.disc.parameters(), strict=True))
    p, f = torch.as_tensor(w.past, dtype=torch.float32), torch.as_tensor(w.future, dtype=torch.float32)
    loss, ade, kp = masked_loss(m, p, f, torch.as_tensor(w.mask), 1.0)
    assert loss.item() > 0 and ade.item() > 0 and kp.item() == 0


def test_transformer_samples_are_its_modes_sorted_by_score():
    w = make_windows(3, absent=0.0)
    m = LearnedPredictor(tiny("transformer", samples=6), rate_hz=RATE)
    s = m.predict_samples(w.past, w.mask, RATE, 6)
    np.testing.assert_allclose(s[:, :, 0], m.predict(w.past, w.mask, RATE), atol=1e-6)  # top mode first
    assert np.abs(s[:, :, 0] - s[:, :, 1]).max() > 0


def test_multimodal_checkpoint_round_trip_and_registry(tmp_path):
    w = make_windows(35, seed=4)
    m, _ = train(w, None, tiny("cvae", epochs=1), progress=False)
    path = save_checkpoint(tmp_path / "cvae.pt", m, m.cfg)
    assert torch.load(path, weights_only=True)["kind"] == "predictor"
    m2, _ = load_checkpoint(path)
    np.testing.assert_array_equal(
        m.predict_samples(w.past, w.mask, RATE), m2.predict_samples(w.past, w.mask, RATE)
    )
    loaded = load_checkpoint_specs([f"cvae={path}"])["cvae"]
    assert loaded.rate == RATE and loaded.params_m > 0 and n_samples(loaded) == 5
    assert n_samples(CVPredictor()) == 1
    assert shipped_specs(tmp_path) == [f"cvae={path}"]
    (tmp_path / "eth").mkdir()
    (tmp_path / "eth" / "ours-hotel.pt").write_bytes(b"")
    (tmp_path / "eth" / "gan-zara1.pt").write_bytes(b"")
    assert scene_specs(tmp_path / "eth", "hotel") == [f"ours={tmp_path / 'eth' / 'ours-hotel.pt'}"]
    assert scene_specs(tmp_path / "missing", "hotel") == []
    with pytest.raises(ValueError, match="NAME=PATH"):
        load_checkpoint_specs([str(path)])


def test_refiner_checkpoints_dispatch_to_refine(tmp_path, monkeypatch):
    from swarmrt import checkpoint

    seen = []

    def fake(ckpt, sampler=None, where=""):
        seen.append((ckpt["kind"], sampler, where))
        return types.SimpleNamespace(params_m=0.1, rate=10.0, name=f"ours-{sampler}")

    monkeypatch.setitem(
        sys.modules, "swarmrt.predictor.refine", types.SimpleNamespace(refiner_from_checkpoint=fake)
    )
    m = LearnedPredictor(tiny("decoupled"), rate_hz=RATE)
    pred = checkpoint.load_checkpoint(save_checkpoint(tmp_path / "p.pt", m, m.cfg), "predictor")
    ck = checkpoint.make_checkpoint("refiner", "diffusion", {}, {}, {}, extra={"predictor": pred})
    path = checkpoint.save_checkpoint(tmp_path / "r.pt", ck)
    out = load_checkpoint_specs([f"refiner={path}"])
    assert [s[:2] for s in seen] == [("refiner", "ddim"), ("refiner", "ddpm")]
    assert set(out) == {"ours-ddim", "ours-ddpm"} and out["ours-ddim"].rate == 10.0


def test_gflops_counted_for_learned_models_only():
    m = LearnedPredictor(tiny("decoupled"), rate_hz=RATE)
    m.params_m = 0.01
    g = gflops(m, agents=10)
    assert g is not None and g > 0
    assert gflops(m, agents=20) > g  # the pooling grows with the agent count
    t = LearnedPredictor(tiny("transformer"), rate_hz=RATE)
    t.params_m = 0.01
    assert gflops(t, agents=10) > 0  # attention counted (fast path disabled while counting)
    assert gflops(CVPredictor()) is None
