"""Tests for the Wander centre path, the triangle-wander scenario and the paper scenario presets.

The full-length tuning check (all six scenarios, closed loop, compared with Table II) is a command, not a
test::

    python -c "from swarmrt.dataset.paper import *; from swarmrt.dataset.stats import format_table; \\
print(format_table({n: run_paper_scenario(n, 0)[1] for n in SCENARIO_NAMES}))"
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import yaml

from swarmrt.config import RunConfig, dump_config, load_config
from swarmrt.dataset.paper import (
    PAPER_TABLE,
    SCENARIO_NAMES,
    formation_side,
    paper_scenario_config,
    record_frames,
    run_paper_scenario,
)
from swarmrt.dataset.stats import compare_to_paper
from swarmrt.scenarios import SCENARIOS, Wander, make_scenario


def _kappa_speed(w: Wander, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p, v, a = w(t)
    sp = np.linalg.norm(v, axis=1)
    return p, sp, np.linalg.norm(np.cross(v, a), axis=1) / sp**3


def test_wander_derivatives_consistent_and_smooth() -> None:
    w = Wander(seed=3, duration=40.0, speed_mean=4.0, curvature_mean=0.15, climb=0.5)
    t, h = np.linspace(0.013, 65.0, 2000), 1e-5  # also past the grid end (constant velocity)
    (pp, vp, _), (pm, vm, _), (_, v, a) = w(t + h), w(t - h), w(t)
    np.testing.assert_allclose((pp - pm) / (2 * h), v, atol=1e-6)
    np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=1e-4)
    _, _, aa = w(np.arange(0, 40.0, 0.001))
    assert np.abs(np.diff(aa, axis=0)).max() < 0.1  # continuous acceleration (jerk < 100 m/s^3)


def test_wander_means_exact_and_seeded() -> None:
    kw = dict(duration=60.0, speed_mean=3.2, speed_std=0.6, curvature_mean=0.18, curvature_std=0.1,
              altitude=2.0, climb=0.5)  # fmt: skip
    p, sp, kap = _kappa_speed(Wander(seed=1, **kw), np.arange(0, 60.0, 0.01))
    assert sp.mean() == pytest.approx(3.2, rel=1e-3) and kap.mean() == pytest.approx(0.18, rel=5e-3)
    assert sp.min() >= 0.9 and p[:, 2].min() >= 1.0 - 1e-9
    assert 0.4 < sp.std() < 0.8
    np.testing.assert_array_equal(
        Wander(seed=1, **kw)(np.arange(5.0))[0], Wander(seed=1, **kw)(np.arange(5.0))[0]
    )
    assert not np.allclose(Wander(seed=2, **kw)(np.arange(5.0))[0], p[::100][:5])
    with pytest.raises(ValueError):
        Wander(accel_frac=0.6, decel_frac=0.5)


def test_triangle_wander_registry_entry() -> None:
    assert "triangle-wander" in SCENARIOS
    sc = make_scenario("triangle-wander", d_ref=1.2, dz=0.6, seed=4, duration=30.0)
    off = sc.reference.offsets
    np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=1e-12)
    assert off[0, 2] - off[1, 2] == pytest.approx(0.6) and sc.name == "triangle-wander"
    np.testing.assert_allclose(np.linalg.norm(off[1, :2] - off[2, :2]), 1.2)
    p, _, _ = sc.reference.ref_all(np.arange(0, 30.0, 0.1))
    assert p[..., 2].min() >= 1.0 - 1e-9  # lowest UAV stays >= 1 m


@pytest.mark.parametrize("dist,dz", [(1.3, 0.5), (1.55, 0.3), (3.45, 0.0)])
def test_formation_side(dist: float, dz: float) -> None:
    s = formation_side(dist, dz)
    off = make_scenario("triangle-wander", d_ref=s, dz=dz).reference.offsets
    d = [np.linalg.norm(off[i] - off[j]) for i, j in itertools.combinations(range(3), 2)]
    assert np.mean(d) == pytest.approx(dist, rel=1e-9)


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_paper_configs_valid(name: str) -> None:
    cfg = paper_scenario_config(name, seed=0)
    assert isinstance(cfg, RunConfig)
    frames = PAPER_TABLE[name]["frames"]
    assert cfg.duration_s == pytest.approx(frames / 10.0) and cfg.steps == 2 * frames
    sc = cfg.build_scenario()
    assert sc.n_uav == 3 and sc.duration == cfg.duration_s
    d = sc.reference.d_ref()
    assert cfg.nmpc.d_min < 0.5 * d[d > 0].min()
    # round trip through YAML (what the dataset manifest stores) and --set overrides
    assert RunConfig.model_validate(yaml.safe_load(dump_config(cfg))) == cfg
    over = load_config(None, ["scenario.name=triangle-wander", "scenario.params.speed_mean=2.5"])
    assert over.build_scenario().reference.x0().shape == (3, 6)
    short = paper_scenario_config(name, seed=1, frames=50, overrides={"nmpc": {"horizon": 12}})
    assert short.duration_s == pytest.approx(5.0) and short.nmpc.horizon == 12
    assert short.scenario.params["seed"] != cfg.scenario.params["seed"]
    with pytest.raises(KeyError):
        paper_scenario_config("nope")


def test_short_u1_end_to_end_and_deterministic() -> None:
    fr, st = run_paper_scenario("U1-Dense", seed=0, frames=200)  # 20 s, 400 control ticks
    assert fr.pos.shape == (200, 3, 3) and fr.rate_hz == 10.0
    np.testing.assert_allclose(np.diff(fr.t), 0.1)
    assert st["frames"] == 200
    rows = {r["quantity"]: r for r in compare_to_paper("U1-Dense", st)}
    for q in ("inter_uav_distance_m.mean", "speed_mps.mean", "turning_intensity_inv_m.mean"):
        assert abs(rows[q]["rel_diff"]) < 0.15, (q, rows[q])
    assert sum(st["intention_counts"].values()) == 200 and min(st["intention_counts"].values()) > 0
    assert fr.pos[..., 2].min() > 1.0
    _, st2 = run_paper_scenario("U1-Dense", seed=0, frames=200)
    assert st2 == st


def test_record_frames_downsamples() -> None:
    class Rec:
        t = np.arange(40) * 0.05
        vel = np.stack([np.arange(40) * 0.05 * 2.0, np.zeros(40), np.zeros(40)], 1)[:, None].repeat(2, 1)
        pos = np.zeros((40, 2, 3))

    fr = record_frames(Rec())
    assert fr.t.shape == (20,) and fr.pos.shape == fr.vel.shape == fr.acc.shape == (20, 2, 3)
    np.testing.assert_allclose(fr.t, np.arange(20) * 0.1)
    np.testing.assert_allclose(fr.acc[..., 0], 2.0)
    assert record_frames(Rec(), n_frames=7).t.shape == (7,)
