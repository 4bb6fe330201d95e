"""The gate toward the constant-velocity prior (``swarmrt.predictor.gate``): still tracks, a synthetic case with
a known answer, and the gated checkpoint round trip. Synthetic data only, except the last test (skipped when
``../shared/data/real`` is absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarmrt.predictor.gate import FEATURES, GatedPredictor, calibrate, cv_forecast, features
from swarmrt.predictor.metrics import ade_fde
from swarmrt.predictor.windows import Windows

RATE = 10.0
REPO = Path(__file__).resolve().parents[2]
SHIPPED_GATED = REPO / "swarmrt" / "predictor" / "checkpoints_real" / "ours-gated.pt"
REAL = REPO.parent / "shared" / "data" / "real"


class DriftingModel:
    """A stand-in base model: exact on moving tracks (it looks the truth up), off by a drift growing to 6 cm on
    slow ones, like the shipped sim-only ``ours`` on a still track (2.4 cm ADE / 5.8 cm FDE)."""

    rate = RATE
    params_m = 0.0

    def __init__(self):
        self.truth: dict[bytes, np.ndarray] = {}  # one agent's past bytes -> its future (12, 3)

    def add(self, past: np.ndarray, future: np.ndarray) -> None:
        for p, f in zip(past.reshape(-1, 8, 3), future.reshape(-1, 12, 3), strict=True):
            self.truth[p.tobytes()] = f

    def predict(self, past, mask, rate_hz):
        out = np.full(past.shape[:2] + (12, 3), np.nan)
        drift = np.linspace(0.005, 0.06, 12)[:, None] * np.array([1.0, 0.0, 0.0])
        for b, a in np.argwhere(mask):
            p = past[b, a]
            slow = np.linalg.norm(p[-1] - p[-2]) * rate_hz < 0.05
            out[b, a] = p[-1] + drift if slow else self.truth[p.tobytes()]
        return out


def _tracks(rng, n: int, still_frac: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """n windows of one agent: half perfectly still, half curving at 1-3 m/s -> past (n, 1, 8, 3), future."""
    t = np.arange(20) / RATE
    out = np.zeros((n, 1, 20, 3))
    for i in range(n):
        p0 = rng.uniform(-5, 5, 3)
        if rng.random() < still_frac:
            out[i, 0] = p0
        else:
            v, w = rng.uniform(1, 3), rng.uniform(-1.0, 1.0)
            out[i, 0, :, 0] = p0[0] + v * np.sin(w * t + 1e-9) / (w + 1e-9)
            out[i, 0, :, 1] = p0[1] + v * (1 - np.cos(w * t)) / (w + 1e-9)
            out[i, 0, :, 2] = p0[2] + 0.3 * t
    return out[:, :, :8], out[:, :, 8:]


def _windows(rng, n: int, base: DriftingModel) -> Windows:
    past, fut = _tracks(rng, n)
    base.add(past, fut)
    return Windows(past, fut, np.ones((n, 1), bool), RATE)


def test_features_are_finite_on_a_still_track():
    past = np.ones((2, 8, 3))
    cv = cv_forecast(past)
    phi = features(past, cv, cv + 0.01, RATE)
    assert phi.shape == (2, len(FEATURES)) and np.all(np.isfinite(phi))
    np.testing.assert_allclose(cv, 1.0)


def test_gate_learns_the_known_answer_and_keeps_still_tracks_still():
    rng = np.random.default_rng(0)
    base = DriftingModel()
    val, test = _windows(rng, 400, base), _windows(rng, 400, base)
    gate, report = calibrate(base, {"val": val}, steps=400)
    assert report["val"]["ade_gated"] <= min(report["val"]["ade_cv"], report["val"]["ade_base"]) + 1e-3
    g = GatedPredictor(base, gate)
    res = {}
    for name, m in (("gated", g), ("base", base)):
        res[name] = ade_fde(m.predict(test.past, test.mask, RATE), test.future, test.mask)
    res["cv"] = ade_fde(cv_forecast(test.past), test.future, test.mask)
    res["cp"] = ade_fde(np.repeat(test.past[:, :, -1:], 12, axis=2), test.future, test.mask)
    best = min(res["cv"][0], res["cp"][0], res["base"][0])
    assert res["gated"][0] <= best + 2e-3, res  # held-out windows: never worse than the best of the three
    still = np.all(test.past == test.past[:, :, -1:], axis=(1, 2, 3))
    w = g.weights(test.past, test.mask, RATE)
    assert np.all(w[still] < 0.1) and np.median(w[~still]) > 0.9
    pred = g.predict(test.past[still], test.mask[still], RATE)
    ade, _ = ade_fde(pred, test.future[still], test.mask[still])
    assert ade <= 0.01  # the base model alone drifts ~3 cm here
    assert (
        ade_fde(base.predict(test.past[still], test.mask[still], RATE), test.future[still], test.mask[still])[
            0
        ]
        > 0.02
    )


def test_gated_checkpoint_round_trip(tmp_path):
    pytest.importorskip("torch")
    from swarmrt.checkpoint import load_checkpoint
    from swarmrt.predictor.gate import save_gated
    from swarmrt.predictor.methods import load_checkpoint_specs, load_one
    from swarmrt.predictor.model import LearnedPredictor, PredictorConfig, save_checkpoint

    cfg = PredictorConfig(width=8, key_width=8, epochs=1)
    save_checkpoint(tmp_path / "b.pt", LearnedPredictor(cfg, rate_hz=RATE), cfg)
    gate = {"features": list(FEATURES), "mean": [0.0] * 7, "std": [1.0] * 7, "coef": [0.0] * 7, "bias": 0.0}
    save_gated(tmp_path / "g.pt", load_checkpoint(tmp_path / "b.pt", "predictor"), gate)
    g, b = load_one(tmp_path / "g.pt"), load_one(tmp_path / "b.pt")
    assert isinstance(g, GatedPredictor) and g.rate == RATE
    assert list(load_checkpoint_specs([f"mine={tmp_path / 'g.pt'}"])) == ["mine"]
    past = np.cumsum(np.random.default_rng(1).normal(size=(2, 3, 8, 3)) * 0.1, axis=2)
    mask = np.array([[True, True, False], [True, False, True]])
    cv = cv_forecast(np.where(mask[..., None, None], past, 0.0))
    want = cv + 0.5 * (b.predict(past, mask, RATE) - cv)  # bias 0, coef 0 -> w = 0.5 everywhere
    got = g.predict(past, mask, RATE)
    np.testing.assert_allclose(got[mask], want[mask], atol=1e-9)
    assert np.all(np.isnan(got[~mask]))
    np.testing.assert_allclose(g.predict_keypoints(past, mask, RATE)[mask], got[mask][:, [2, 5, 8, 11]])
    bad = {**gate, "features": ["speed"]}
    save_gated(tmp_path / "bad.pt", load_checkpoint(tmp_path / "b.pt", "predictor"), bad)
    with pytest.raises(ValueError, match="features"):
        load_one(tmp_path / "bad.pt")


@pytest.mark.skipif(not SHIPPED_GATED.is_file(), reason="no gated checkpoint shipped")
def test_shipped_gated_model_stays_within_1cm_on_a_still_track():
    pytest.importorskip("torch")
    from swarmrt.predictor.methods import load_one

    g = load_one(SHIPPED_GATED)
    past = np.tile(np.array([1.0, -2.0, 1.5]), (3, 2, 8, 1))
    past[1] += np.array([5.0, 0.0, -1.0])
    mask = np.ones((3, 2), bool)
    ade, fde = ade_fde(g.predict(past, mask, RATE), np.repeat(past[:, :, -1:], 12, axis=2), mask)
    assert ade <= 0.01 and fde <= 0.02


@pytest.mark.skipif(not (REAL / "crazyflie_mocap").is_dir(), reason="real recordings absent")
def test_shipped_gated_model_is_not_worse_than_cv_on_held_out_crazyflie_files():
    pytest.importorskip("torch")
    if not SHIPPED_GATED.is_file():
        pytest.skip("no gated checkpoint shipped")
    from swarmrt.predictor.methods import load_one
    from swarmrt.predictor.recordings import recording_windows

    w = recording_windows([REAL / "crazyflie_mocap"], "test", stride=5)[0]["crazyflie_mocap"]
    g = load_one(SHIPPED_GATED)
    gated = ade_fde(g.predict(w.past, w.mask, RATE), w.future, w.mask)[0]
    cv = ade_fde(cv_forecast(w.past), w.future, w.mask)[0]
    assert gated <= cv + 0.002
