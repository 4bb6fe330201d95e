"""Tests for swarmrt.metrics on hand-made cases with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmrt.metrics import (
    LiveMetrics,
    all_pairs,
    constrained_pairs,
    d_ref_vector,
    formation_errors,
    formation_rmse,
    min_separation,
    min_separation_where,
    pair_distances,
    run_metrics,
    summarize,
    tracking_errors,
    tracking_rmse,
)

D = 1.2


def triangle(k: int = 20, d: float = D, v: float = 8.0) -> np.ndarray:
    """Equilateral triangle of side d translating along x at v m/s, dt = 0.05 s: (K, 3, 3)."""
    base = np.array([[0.0, 0.0, 2.0], [d, 0.0, 2.0], [d / 2, d * math.sqrt(3) / 2, 2.0]])
    shift = np.zeros((k, 1, 3))
    shift[:, 0, 0] = v * 0.05 * np.arange(k)
    return base[None] + shift


def dref_matrix(m: int = 3, d: float = D) -> np.ndarray:
    dm = np.full((m, m), d)
    np.fill_diagonal(dm, 0.0)
    return dm


def test_pairs_and_distances():
    assert all_pairs(3) == [(0, 1), (0, 2), (1, 2)]
    dist, pairs = pair_distances(triangle())
    assert pairs == all_pairs(3) and dist.shape == (20, 3)
    np.testing.assert_allclose(dist, D)


def test_triangle_zero_formation_error_matrix_and_dict():
    pos = triangle()
    e = formation_errors(pos, all_pairs(3), dref_matrix())
    assert e.shape == (20, 3)
    np.testing.assert_allclose(e, 0.0, atol=1e-12)
    d = {(0, 1): D, (2, 0): D, (1, 2): D}  # either key order
    assert formation_rmse(pos, None, d) == pytest.approx(0.0, abs=1e-12)


def test_formation_error_sign_and_rmse_with_skip():
    pos = triangle()
    pos[:5, 1, 0] += 0.5  # warm-up: UAV 1 too far out
    e = formation_errors(pos, [(0, 1)], dref_matrix())
    assert e[0, 0] == pytest.approx(0.5)
    assert formation_rmse(pos, [(0, 1)], dref_matrix(), skip=5) == pytest.approx(0.0, abs=1e-12)
    # stretched triangle: every distance 10 % too long -> RMSE 0.1 d
    big = triangle(d=1.1 * D)
    assert formation_rmse(big, None, dref_matrix()) == pytest.approx(0.1 * D)


def test_constrained_pairs_nan_and_zero():
    dm = np.array([[0, 1.0, np.nan], [1.0, 0, 0.0], [np.nan, 0.0, 0]])
    assert constrained_pairs(dm) == [(0, 1)]
    assert np.isnan(d_ref_vector([(0, 2)], dm)[0])
    assert constrained_pairs({(1, 0): 0.8, (2, 1): None}) == [(0, 1)]


def test_constant_offset_tracking_rmse():
    ref = triangle()
    pos = ref + np.array([0.0, 0.1, 0.0])
    np.testing.assert_allclose(tracking_errors(pos, ref), 0.1)
    overall, per = tracking_rmse(pos, ref)
    assert overall == pytest.approx(0.1) and per.shape == (3,)
    np.testing.assert_allclose(per, 0.1)
    with pytest.raises(ValueError):
        tracking_errors(pos[:, :2], ref)


def test_tracking_rmse_per_uav_differs():
    ref = np.zeros((4, 2, 3))
    pos = ref.copy()
    pos[:, 1, 2] = 0.3
    overall, per = tracking_rmse(pos, ref)
    np.testing.assert_allclose(per, [0.0, 0.3])
    assert overall == pytest.approx(math.sqrt(0.3**2 / 2))


def test_min_separation_crossing():
    # UAV 0 flies +x along y=0, UAV 1 flies -x along y=0.4: closest 0.4 m at tick 10
    s = np.linspace(-1.0, 1.0, 21)
    pos = np.zeros((21, 2, 3))
    pos[:, 0, 0] = s
    pos[:, 1, 0] = -s
    pos[:, 1, 1] = 0.4
    assert min_separation(pos) == pytest.approx(0.4)
    where = min_separation_where(pos)
    assert where.pair == (0, 1) and where.tick == 10


def test_min_separation_single_uav_and_nan():
    assert math.isnan(min_separation(np.zeros((5, 1, 3))))
    pos = triangle()
    pos[3, 0] = np.nan
    assert min_separation(pos) == pytest.approx(D)


def test_summarize_known():
    s = summarize(range(1, 101))
    assert s["n"] == 100 and s["min"] == 1 and s["max"] == 100
    assert s["mean"] == pytest.approx(50.5) and s["median"] == pytest.approx(50.5)
    assert s["p90"] == pytest.approx(90.1) and s["p99"] == pytest.approx(99.01)
    assert summarize(np.array([2.0, np.nan]))["n"] == 1


def test_summarize_empty():
    s = summarize([])
    assert s["n"] == 0
    assert set(s) == {"min", "median", "mean", "p90", "p99", "max", "n"}
    assert all(math.isnan(s[k]) for k in s if k != "n")
    assert summarize(np.array([]))["n"] == 0


def test_run_metrics():
    ref = triangle()
    pos = ref + np.array([0.1, 0.0, 0.0])
    m = run_metrics(pos, ref, dref_matrix())
    assert m["formation_rmse"] == pytest.approx(0.0, abs=1e-12)
    assert m["tracking_rmse"] == pytest.approx(0.1)
    assert m["min_separation"] == pytest.approx(D) and m["ticks"] == 20


def test_live_metrics_matches_batch():
    ref = triangle()
    pos = ref.copy()
    pos[:, 2, 1] += 0.2  # UAV 2 offset: formation and tracking errors
    pos[7, 0, 0] += 0.3  # one tick where UAV 0 closes in on UAV 1
    live = LiveMetrics(dref_matrix(), skip=2)
    for k in range(pos.shape[0]):
        live.update(0.05 * k, pos[k], ref[k])
    snap = live.snapshot()
    assert snap["ticks"] == 20 and snap["t"] == pytest.approx(0.95)
    assert snap["formation_rmse"] == pytest.approx(formation_rmse(pos, None, dref_matrix(), skip=2))
    assert snap["tracking_rmse"] == pytest.approx(tracking_rmse(pos, ref, skip=2)[0])
    where = min_separation_where(pos)
    assert snap["min_sep"] == pytest.approx(where.value) and snap["min_sep_pair"] == (0, 1)
    assert snap["min_sep_t"] == pytest.approx(0.35)
    assert snap["tracking_err_now"] == pytest.approx(
        float(np.sqrt(np.mean(tracking_errors(pos, ref)[-1] ** 2)))
    )
    line = live.status_line()
    assert "\n" not in line and "rmse" in line and "@0-1" in line


def test_live_metrics_before_first_update_and_without_dref():
    live = LiveMetrics()
    assert live.snapshot()["ticks"] == 0
    assert isinstance(live.status_line(), str)
    live.update(0.0, np.zeros((2, 3)) + [[0, 0, 0], [1, 0, 0]], np.zeros((2, 3)))
    snap = live.snapshot()
    assert math.isnan(snap["formation_rmse"]) and snap["min_sep"] == pytest.approx(1.0)
