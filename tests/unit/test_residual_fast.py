"""Fast sampling of the diffusion residual: shapes, seeded determinism, the reuse/shift rule, the
``diffusion-fast`` preset and the quality table against the full sampler."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from swarmrt.residual import make_residual, shipped_checkpoint  # noqa: E402
from swarmrt.residual.diffusion import FAST_SAMPLING  # noqa: E402
from swarmrt.residual.fastsample import CONFIGS, FULL, forecast_quality  # noqa: E402
from swarmrt.residual.learned import ResidualWindows  # noqa: E402

CKPT = shipped_checkpoint("diffusion")


def track(n: int, seed: int = 0) -> ResidualWindows:
    """n consecutive-tick windows of one synthetic track (window i + 1 is window i one tick later)."""
    rng = np.random.default_rng(seed)
    f = rng.normal(0, 0.3, (n + 18, 15))
    f[:, 2] += 2.0
    f[:, 11] += 9.81
    hist = np.stack([f[i : i + 10] for i in range(n)])
    plan = np.stack([f[i + 10 : i + 18, :6] for i in range(n)])
    return ResidualWindows(
        hist, plan, np.stack([f[i + 10 : i + 18, 12:15] for i in range(n)]), np.full(n, "syn")
    )


@pytest.fixture(scope="module")
def model():
    if not CKPT.is_file():
        pytest.skip("no shipped diffusion checkpoint")
    return make_residual("diffusion", CKPT)


@pytest.mark.parametrize("name", ["dm-d1s2", "dm-d2s4", "dm-d1s4"])
def test_shapes_and_seeded_determinism(model, name):
    w = track(5)
    model.set_sampling(**CONFIGS[name])
    model.generator.manual_seed(7)
    a = model.forecast(w.hist, w.plan)
    model.generator.manual_seed(7)
    b = model.forecast(w.hist, w.plan)
    assert a[0].shape == a[1].shape == (5, 8, 3)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    c = model.forecast(w.hist, w.plan)  # the generator moved on: new samples
    assert not np.array_equal(a[1], c[1])
    model.set_sampling(**FULL)


def test_reuse_shifts_the_forecast_on_consecutive_ticks_only(model):
    w = track(6)
    model.set_sampling(steps=1, samples=2, resample_every=3)
    outs = [model.forecast(w.hist[i : i + 1], w.plan[i : i + 1])[0][0] for i in range(4)]
    np.testing.assert_array_equal(outs[1], np.concatenate([outs[0][1:], outs[0][-1:]]))
    np.testing.assert_array_equal(outs[2], np.concatenate([outs[0][2:], outs[0][-1:], outs[0][-1:]]))
    assert not np.array_equal(outs[3][:5], outs[0][3:])  # R = 3: the fourth tick samples again
    same = [model.forecast(w.hist[:1], w.plan[:1])[0] for _ in range(2)]  # not one tick later: resample
    assert not np.array_equal(same[0], same[1])
    model.set_sampling(**FULL)


def test_diffusion_fast_preset_and_bad_values(model):
    fast = make_residual("diffusion-fast", CKPT)
    assert (fast.ddim_steps, fast.samples, fast.resample_every) == (
        FAST_SAMPLING["steps"],
        FAST_SAMPLING["samples"],
        FAST_SAMPLING["resample_every"],
    )
    assert (model.ddim_steps, model.samples, model.resample_every) == (
        5,
        8,
        1,
    )  # the plain name: full sampler
    with pytest.raises(ValueError, match="resample_every"):
        fast.set_sampling(resample_every=0)
    with pytest.raises(ValueError, match="unknown residual model"):
        make_residual("gp-fast", shipped_checkpoint("gp"))


def test_quality_table_is_relative_to_the_full_sampler(model):
    w = track(40, seed=3)
    q = forecast_quality(model, w, {"dm-d1s2": CONFIGS["dm-d1s2"]}, streams=4)
    assert set(q) == {"full", "dm-d1s2"}
    assert q["full"]["vs_full"] == 0.0 and q["full"]["horizon_rel_pct"] == 0.0
    assert q["dm-d1s2"]["vs_full"] > 0.0
    rel = 100 * (q["dm-d1s2"]["horizon"] / q["full"]["horizon"] - 1)
    assert q["dm-d1s2"]["horizon_rel_pct"] == pytest.approx(rel)
    assert (model.ddim_steps, model.samples) == (5, 8)  # restored


def test_run_config_selects_the_fast_sampler_with_the_plain_checkpoint():
    from swarmrt.config import load_config

    cfg = load_config(None, ["agent.residual=diffusion-fast"], preset="demo")
    choice = cfg.residual_for(0)
    assert choice.model == "diffusion-fast" and choice.ckpt == str(CKPT)
    cfg = load_config(None, ["agent.residual=dnn+dob"], preset="demo")
    assert cfg.residual_for(0).ckpt == str(shipped_checkpoint("dnn+dob"))
