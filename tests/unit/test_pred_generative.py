"""Generative protocols of the predictor: best-of-S per agent and joint (scene-level), and calibration.

Synthetic samples with a known law (numpy only), plus the eval rows of a stand-in sampler and the shipped
diffusion refiner's ``predict_samples``.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmrt.predictor.calibration import Calibration, interval_ranks, plot
from swarmrt.predictor.metrics import joint_per_agent, per_agent, protocol


def _scene(rng, B=40, A=4, S=20, T=12, sigma=0.3):
    """Truth (B, A, T, 3) and S samples (B, A, S, T, 3) drawn around it with std ``sigma`` [m]."""
    fut = np.cumsum(rng.normal(size=(B, A, T, 3)) * 0.2, axis=2)
    pred = fut[:, :, None] + rng.normal(size=(B, A, S, T, 3)) * sigma
    return fut, pred


def test_best_of_20_below_the_mean_and_joint_between():
    """Two modes: 5 of 20 samples near the truth (0.1 m), 15 around an offset of 1 m on a random axis, so the
    sample mean sits ~0.75 m off while best-of-20 finds the true mode."""
    rng = np.random.default_rng(0)
    fut, pred = _scene(rng, sigma=0.1)
    off = np.zeros((*pred.shape[:2], 1, 1, 3))
    np.put_along_axis(off, rng.integers(0, 3, size=(*pred.shape[:2], 1, 1, 1)), 1.0, axis=-1)
    pred[:, :, 5:] += off
    mask = np.ones(fut.shape[:2], bool)
    mask[::3, -1] = False  # absent agents carry NaN and must not count
    pred[~mask], fut[~mask] = np.nan, np.nan
    mean_ade, mean_fde = per_agent(pred.mean(axis=2), fut, mask)
    ade, fde = per_agent(pred, fut, mask)
    jade, jfde = joint_per_agent(pred, fut, mask)
    assert ade.shape == jade.shape == (mask.sum(),)
    # per agent, the joint pick can never beat the per-agent minimum
    assert np.all(jade >= ade - 1e-12) and np.all(jfde >= fde - 1e-12)
    assert jade.mean() > ade.mean() + 0.005  # 4 agents rarely share their best sample
    assert ade.mean() < 0.2 < 0.6 < mean_ade.mean() and fde.mean() < 0.3 < 0.6 < mean_fde.mean()
    # a sample of the wrong mode is worse than the best; the joint pick sits between the two
    one_ade, _ = per_agent(pred[:, :, -1], fut, mask)
    assert ade.mean() < jade.mean() < one_ade.mean()


def test_joint_by_hand_and_single_agent_equals_per_agent():
    fut = np.zeros((1, 2, 1, 3))
    pred = np.zeros((1, 2, 2, 1, 3))
    pred[0, 0, :, 0, 0] = [0.0, 1.0]  # agent 0 best with sample 0
    pred[0, 1, :, 0, 0] = [3.0, 0.5]  # agent 1 best with sample 1; scene means 1.5 vs 0.75 -> sample 1
    jade, jfde = joint_per_agent(pred, fut, np.ones((1, 2), bool))
    np.testing.assert_allclose(jade, [1.0, 0.5])
    np.testing.assert_allclose(jfde, [1.0, 0.5])
    ade, _ = per_agent(pred, fut, np.ones((1, 2), bool))
    np.testing.assert_allclose(ade, [0.0, 0.5])
    rng = np.random.default_rng(1)
    f1, p1 = _scene(rng, B=10, A=1)
    m1 = np.ones((10, 1), bool)
    np.testing.assert_allclose(joint_per_agent(p1, f1, m1)[0], per_agent(p1, f1, m1)[0])
    assert protocol(20, joint=True) == "best-of-20-joint" and protocol(1, joint=True) == "deterministic"
    with pytest.raises(ValueError):
        joint_per_agent(p1[:, :, 0], f1, m1)


def test_interval_ranks():
    assert interval_ranks(20, 0.9) == (1, 20, pytest.approx(19 / 21))
    k, r, nom = interval_ranks(199, 0.9)
    assert (k, r) == (10, 190) and nom == pytest.approx(0.9)
    with pytest.raises(ValueError):
        interval_ranks(1)


@pytest.mark.parametrize("S", [20, 99])
def test_coverage_of_a_calibrated_gaussian_sampler_is_nominal(S, tmp_path):
    """Truth and samples drawn from the same Gaussian (per window a random mean and per-axis std): coverage
    ~ nominal per horizon step, error / spread ~ sqrt((S+1)/(S-1)); a sampler half as wide is caught."""
    rng = np.random.default_rng(S)
    N, T = 3000, 12
    mu = rng.normal(size=(N, 1, T, 3))
    sd = np.exp(rng.normal(size=(N, 1, 1, 3)) * 0.5) * np.linspace(0.2, 1.0, T)[None, None, :, None]
    truth = (mu + sd * rng.normal(size=(N, 1, T, 3)))[:, 0]
    good, tight = Calibration(), Calibration()
    for a in range(0, N, 1000):  # chunks accumulate
        x = mu[a : a + 1000] + sd[a : a + 1000] * rng.normal(size=(1000, S, T, 3))
        good.add(x, truth[a : a + 1000])
        tight.add(mu[a : a + 1000] + 0.5 * (x - mu[a : a + 1000]), truth[a : a + 1000])
    g, t = good.summary(), tight.summary()
    assert len(g["coverage"]) == T and g["agent_windows"] == N
    assert abs(g["coverage_mean"] - g["nominal"]) < 0.01
    assert max(abs(c - g["nominal"]) for c in g["coverage"]) < 0.03
    assert g["error_over_spread"] == pytest.approx(g["calibrated_ratio"], rel=0.04)
    assert g["spearman"] > 0.5  # wider samples where the truth scatters more
    assert t["coverage_mean"] < g["nominal"] - 0.15
    assert t["error_over_spread"] > 1.8 * g["calibrated_ratio"]
    png = plot({"good": g, "tight": t}, tmp_path / "cal.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


class _Sampler:
    """Stand-in calibrated sampler: the truth and the S samples are draws around one centre (std ``sigma``)."""

    samples, params_m, rate = 20, 0.0, 0.0

    def __init__(self, fut, sigma=0.3):
        self.fut, self.sigma, self.rng = fut, sigma, np.random.default_rng(0)

    def _truth(self, past):
        i = self.order.get(float(past[0, 0, 0, 0]))
        if i is None:  # the latency probe's random scene
            return np.zeros((*past.shape[:2], 12, 3))
        return self.fut[i : i + len(past)]

    def predict_samples(self, past, mask, rate_hz=None, samples=20):
        f = self._truth(past)
        centre = f + self.sigma * self.rng.normal(size=f.shape)
        return centre[:, :, None] + self.sigma * self.rng.normal(size=(*f.shape[:2], samples, *f.shape[2:]))

    def predict(self, past, mask, rate_hz=None):
        return self.predict_samples(past, mask, rate_hz, 20).mean(2)


def test_eval_rows_have_the_three_protocols_and_calibration():
    from swarmrt.evaluation.prediction import _rows
    from swarmrt.predictor.windows import Windows

    rng = np.random.default_rng(3)
    B, A = 130, 3
    past = np.cumsum(rng.normal(size=(B, A, 8, 3)), axis=2)
    past[:, 0, 0, 0] = np.arange(B)  # an index the stand-in reads back
    fut = past[:, :, -1:] + np.cumsum(rng.normal(size=(B, A, 12, 3)) * 0.2, axis=2)
    w = Windows(past, fut, np.ones((B, A), bool), 10.0)
    m = _Sampler(fut)
    m.order = {float(i): i for i in range(B)}
    cal: dict = {}
    rows = {r["protocol"]: r for r in _rows("stand-in", m, w, 20, cal)}
    assert set(rows) == {"deterministic", "best-of-20", "best-of-20-joint"}
    # joint (3 agents share one draw) above per-agent
    assert rows["best-of-20"]["ade_m"] < rows["best-of-20-joint"]["ade_m"]
    assert rows["best-of-20"]["fde_m"] < rows["best-of-20-joint"]["fde_m"]
    for r in rows.values():
        assert {"method", "ade_m", "fde_m", "protocol"} <= set(r) and r["agents"] == B * A
    c = cal["stand-in"]
    assert c["agent_windows"] == B * A and abs(c["coverage_mean"] - c["nominal"]) < 0.04


def test_shipped_refiner_predict_samples():
    pytest.importorskip("torch")
    from swarmrt.predictor.methods import CKPT_DIR, load_checkpoint_specs, n_samples

    path = CKPT_DIR / "refiner.pt"
    if not path.is_file():
        pytest.skip("no shipped refiner")
    ref = load_checkpoint_specs([f"refiner={path}"])["ours-ddim"]
    assert n_samples(ref) > 1
    rng = np.random.default_rng(0)
    past = np.cumsum(rng.normal(size=(2, 3, 8, 3)) * 0.3, axis=2)
    mask = np.array([[True, True, False], [True, False, False]])
    out = ref.predict_samples(past, mask, 10.0, 6)
    assert out.shape == (2, 3, 6, 12, 3)
    assert np.all(np.isfinite(out[mask])) and np.all(np.isnan(out[~mask]))
    coarse = ref.predictor.predict(past, mask, 10.0)
    assert out[mask].std(1).mean() > 1e-4  # the samples differ
    # the sampled corrections are of the residual's scale (metres), around the coarse forecast
    assert np.abs(out[mask] - coarse[mask][:, None]).mean() < 1.0


def test_rotate_xy_is_one_rigid_motion_per_agent():
    torch = pytest.importorskip("torch")
    from swarmrt.predictor.refine import rotate_xy

    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(64, 8, 3, dtype=torch.float64), torch.randn(64, 12, 3, dtype=torch.float64)
    ra, rb = rotate_xy([a, b], g)
    torch.testing.assert_close(ra[..., 2], a[..., 2])  # z untouched
    torch.testing.assert_close(ra.norm(dim=-1), a.norm(dim=-1), atol=1e-6, rtol=1e-6)
    # the same orthogonal map for both tensors of one agent: cross inner products are kept
    ip = torch.einsum("nti,nsi->nts", ra, rb)
    torch.testing.assert_close(ip, torch.einsum("nti,nsi->nts", a, b), atol=1e-6, rtol=1e-6)
    assert not torch.allclose(ra, a)
    dets = torch.linalg.det(torch.linalg.lstsq(a[..., :2], ra[..., :2]).solution)
    assert (dets < 0).any() and (dets > 0).any()  # flips and proper rotations both occur
