"""Learned predictor: shapes, axis independence, training, checkpoints, input checks, key-point reference."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from swarmrt.predictor.model import (  # noqa: E402
    LearnedPredictor,
    PredictorConfig,
    keypoints_to_reference,
    load_checkpoint,
    save_checkpoint,
)
from swarmrt.predictor.train import augment, evaluate, train  # noqa: E402

RATE = 10.0


def make_windows(n=240, agents=3, seed=0, absent=0.1):
    """Constant-velocity / constant-turn-rate tracks, 20 frames at RATE Hz, split 8 + 12; some agents absent."""
    rng = np.random.default_rng(seed)
    t = np.arange(20) / RATE
    p0 = rng.uniform(-5, 5, (n, agents, 1, 3))
    speed = rng.uniform(0.5, 3.0, (n, agents, 1))
    head = rng.uniform(0, 2 * np.pi, (n, agents, 1))
    omega = rng.choice([0.0, 0.5, -0.5], (n, agents, 1))
    vz = rng.uniform(-0.5, 0.5, (n, agents, 1))
    ang = head + omega * t
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(omega == 0, speed * np.cos(head) * t, speed / omega * (np.sin(ang) - np.sin(head)))
        y = np.where(omega == 0, speed * np.sin(head) * t, -speed / omega * (np.cos(ang) - np.cos(head)))
    seq = p0 + np.stack([x, y, vz * t], axis=-1)
    mask = rng.random((n, agents)) > absent
    mask[:, 0] = True
    seq[~mask] = np.nan
    return SimpleNamespace(past=seq[:, :, :8], future=seq[:, :, 8:], mask=mask, rate_hz=RATE)


def tiny(model="decoupled", **kw):
    base = dict(model=model, width=24, key_width=16, epochs=2, batch=35, seed=0, num_threads=2)
    base.update(kw)
    return PredictorConfig(**base)


@pytest.mark.parametrize("name", ["decoupled", "coupled", "lstm", "tcn", "transformer", "cvae", "gan"])
def test_output_shapes(name):
    w = make_windows(5)
    m = LearnedPredictor(tiny(name), rate_hz=RATE)
    out = m.predict(w.past, w.mask, RATE)
    assert out.shape == (5, 3, 12, 3)
    assert np.isfinite(out[w.mask]).all() and np.isnan(out[~w.mask]).all()
    assert m.predict_keypoints(w.past, w.mask, RATE).shape == (5, 3, 4, 3)


def test_axis_decoders_are_independent():
    torch.manual_seed(0)
    m = LearnedPredictor(tiny("decoupled"))
    w = make_windows(4, absent=0.0)
    past, mask = torch.as_tensor(w.past, dtype=torch.float32), torch.as_tensor(w.mask)
    head = m.net.head
    traj, _ = m(past, mask)
    # d x̂ / dθ(Γ_y), dθ(Γ_z) is exactly zero (unused); d x̂ / dθ(Γ_x) is not.
    g = torch.autograd.grad(
        traj[..., 0].sum(), list(head.gamma.parameters()), allow_unused=True, retain_graph=True
    )
    n_x = len(list(head.gamma[0].parameters()))
    assert any(gi is not None and gi.abs().sum() > 0 for gi in g[:n_x])
    assert all(gi is None or torch.count_nonzero(gi) == 0 for gi in g[n_x:])
    # Φ_z reaches x̂ only through Ψ: with Ψ's output layer zeroed (ξ_k constant) perturbing Φ_z leaves x̂ unchanged.
    with torch.no_grad():
        head.psi[-1].weight.zero_()
        x0 = m(past, mask)[0][..., 0].clone()
        for p in head.phi[2].parameters():
            p.add_(torch.randn_like(p))
        x1, z1 = m(past, mask)[0][..., 0], m(past, mask)[1][..., 2]
    assert torch.equal(x0, x1)
    assert z1.abs().sum() > 0


def test_loss_decreases_and_training_is_deterministic():
    w, v = make_windows(240, seed=1), make_windows(60, seed=2)
    cfg = tiny("decoupled", epochs=3, lr=3e-3)
    m, hist = train(w, v, cfg, progress=False)
    assert len(hist) == 3 and hist[-1]["loss"] < hist[0]["loss"]
    assert {"val_ade", "val_fde", "lr"} <= set(hist[0])
    m2, hist2 = train(w, v, cfg, progress=False)
    assert [h["loss"] for h in hist] == [h["loss"] for h in hist2]
    np.testing.assert_array_equal(m.predict(v.past, v.mask), m2.predict(v.past, v.mask))
    e = evaluate(m, v.past.astype(np.float32), v.future.astype(np.float32), v.mask)
    assert e["fde"] >= e["ade"] > 0


def test_lr_halved_after_milestone():
    w = make_windows(70, seed=3)
    _, hist = train(w, None, tiny("tcn", epochs=3, lr_milestones=(2,), batch=70), progress=False)
    assert [h["lr"] for h in hist] == pytest.approx([5e-4, 5e-4, 2.5e-4])


def test_augment_time_reverse_and_rotation():
    w = make_windows(10, absent=0.0)
    rng = np.random.default_rng(0)
    cfg = tiny(aug_rotate=False, aug_flip=False, aug_time_reverse=True)
    p, f = augment(w.past, w.future, cfg, rng)
    seq = np.concatenate([w.past, w.future], axis=2)
    for b in range(10):
        got = np.concatenate([p[b], f[b]], axis=1)
        assert np.allclose(got, seq[b]) or np.allclose(got, seq[b][:, ::-1])
    cfg = tiny(aug_rotate=True, aug_flip=True)
    p, f = augment(w.past, w.future, cfg, rng)
    step = np.linalg.norm(np.diff(np.concatenate([p, f], 2), axis=2), axis=-1)
    np.testing.assert_allclose(step, np.linalg.norm(np.diff(seq, axis=2), axis=-1), atol=1e-9)
    np.testing.assert_allclose(p[..., 2], w.past[..., 2])


def test_checkpoint_round_trip(tmp_path):
    w = make_windows(70, seed=4)
    m, _ = train(w, None, tiny("coupled", epochs=1), progress=False)
    path = save_checkpoint(tmp_path / "p.pt", m, m.cfg, data_hash="abc", metrics={"val_ade": 0.5})
    m2, ck = load_checkpoint(path)
    assert ck["kind"] == "predictor" and ck["model"] == "coupled" and ck["metrics"]["val_ade"] == 0.5
    assert ck["provenance"]["data_hash"] == "abc" and ck["extra"]["rate_hz"] == RATE
    assert m2.cfg == m.cfg and m2.rate_hz == RATE
    torch.testing.assert_close(m2.scale, m.scale)
    np.testing.assert_array_equal(m.predict(w.past, w.mask, RATE), m2.predict(w.past, w.mask, RATE))
    assert not list(tmp_path.glob("*.tmp*"))


def test_checkpoint_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        load_checkpoint(tmp_path / "missing.pt")
    m = LearnedPredictor(tiny())
    path = save_checkpoint(tmp_path / "p.pt", m, m.cfg)
    ck = torch.load(path, weights_only=True)
    torch.save({**ck, "format_version": 99}, tmp_path / "v.pt")
    with pytest.raises(ValueError, match="format version 99 is not supported"):
        load_checkpoint(tmp_path / "v.pt")
    torch.save({**ck, "model": "nope"}, tmp_path / "u.pt")
    with pytest.raises(ValueError, match="unknown model 'nope'"):
        load_checkpoint(tmp_path / "u.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable"):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(ValueError, match="unknown"):
        PredictorConfig(model="nope")


def test_bad_inputs():
    w = make_windows(3, absent=0.0)
    m = LearnedPredictor(tiny(), rate_hz=RATE)
    past = w.past.copy()
    past[1, 2, 4, 0] = np.nan
    with pytest.raises(ValueError, match=r"NaN/inf for present agent \(scene 1, agent 2\)"):
        m.predict(past, w.mask, RATE)
    mask = w.mask.copy()
    mask[1, 2] = False
    assert np.isnan(m.predict(past, mask, RATE)[1, 2]).all()  # absent agent's NaN is fine
    with pytest.raises(ValueError, match=r"\(B, A, 8, 3\)"):
        m.predict(w.past[:, :, :6], w.mask, RATE)
    with pytest.raises(ValueError, match="mask"):
        m.predict(w.past, w.mask[:, :2], RATE)
    with pytest.raises(ValueError, match="trained at 10.0 Hz"):
        m.predict(w.past, w.mask, 30.0)


def test_keypoints_to_reference_passes_through_knots():
    rng = np.random.default_rng(0)
    kp = rng.normal(size=(3, 4, 3))
    p_last = rng.normal(size=(3, 3))
    dt, t0 = 0.1, 2.0
    t_kp = t0 + dt * np.array([3, 6, 9, 12])
    ref = keypoints_to_reference(kp, t0, dt, np.concatenate([[t0], t_kp]), p_last=p_last)
    assert ref.shape == (3, 5, 3)
    np.testing.assert_allclose(ref[:, 0], p_last, atol=1e-12)
    np.testing.assert_allclose(ref[:, 1:], kp, atol=1e-12)
    # straight-line key points -> exact line in between and beyond (linear extrapolation)
    v = np.array([1.0, -2.0, 0.5])
    line = np.zeros((1, 3)) + v * (t_kp - t0)[:, None]
    tq = np.linspace(t0, t0 + 1.5, 16)
    ref = keypoints_to_reference(line[None], t0, dt, tq, p_last=np.zeros((1, 3)))
    np.testing.assert_allclose(ref[0], v * (tq - t0)[:, None], atol=1e-12)
    ref = keypoints_to_reference(kp, t0, dt, t_kp)  # without p_last: through the 4 key points
    np.testing.assert_allclose(ref, kp, atol=1e-12)
    with pytest.raises(ValueError, match=r"\(A, 4, 3\)"):
        keypoints_to_reference(kp[:, :3], t0, dt, t_kp)


def test_cli_main_writes_checkpoint(tmp_path, monkeypatch, capsys):
    import sys
    import types

    from swarmrt.predictor import train as train_mod

    calls = []

    def fake_windows(path, scenarios, split, **_):
        calls.append((str(path), scenarios, split))
        return make_windows(70 if split == "train" else 35, seed=len(calls))

    monkeypatch.setitem(
        sys.modules, "swarmrt.predictor.windows", types.SimpleNamespace(windows_from_dataset=fake_windows)
    )
    out = tmp_path / "m.pt"
    rc = train_mod.main(
        [
            "--data",
            str(tmp_path),
            "--out",
            str(out),
            "--model",
            "tcn",
            "--epochs",
            "1",
            "--width",
            "16",
            "--quiet",
        ]
    )
    assert rc == 0 and [c[2] for c in calls] == ["train", "val"]
    m, ck = load_checkpoint(out)
    assert ck["model"] == "tcn" and set(ck["metrics"]) == {"val_ade", "val_fde", "best_epoch"}
    assert len(ck["provenance"]["data_hash"]) == 16 and "wrote" in capsys.readouterr().out
