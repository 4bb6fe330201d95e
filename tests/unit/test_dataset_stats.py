"""Tests for swarmrt.dataset.stats and the published Table II in swarmrt.dataset.paper."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from swarmrt.dataset.paper import PAPER_TABLE, SCENARIO_NAMES
from swarmrt.dataset.stats import compare_to_paper, format_table, scenario_stats, turning_intensity
from swarmrt.scenarios import triangle_offsets


def _circle_swarm(k: int = 200, radius: float = 10.0, speed: float = 4.0, d: float = 2.0):
    """Triangle of side d on a horizontal circle; pos, vel, acc (K, 3, 3) at 10 Hz."""
    th = speed / radius * np.arange(k) / 10.0
    c, s, z = np.cos(th), np.sin(th), np.zeros(k)
    p = np.stack([radius * c, radius * s, z + 5.0], 1)
    v = speed * np.stack([-s, c, z], 1)
    a = -(speed**2) / radius * np.stack([c, s, z], 1)
    off = triangle_offsets(d)
    rep = lambda x: np.repeat(x[:, None], 3, axis=1)  # noqa: E731
    return p[:, None] + off, rep(v), rep(a)


def test_circle_stats() -> None:
    pos, vel, acc = _circle_swarm()
    k = pos.shape[0]
    intention = np.array([0] * 100 + [1] * 60 + [2] * 40)
    sector = np.arange(k) % 8 + 1
    st = scenario_stats(pos, vel, acc, 10.0, intention, sector)
    assert st["frames"] == k and st["rate_hz"] == 10.0
    assert (
        st["inter_uav_distance_m"]["mean"] == pytest.approx(2.0) and st["inter_uav_distance_m"]["std"] < 1e-9
    )
    assert st["speed_mps"]["mean"] == pytest.approx(4.0) and st["speed_mps"]["std"] < 1e-9
    assert st["turning_intensity_inv_m"]["mean"] == pytest.approx(0.1)  # 1 / radius
    assert st["intention_counts"] == {"accelerating": 60, "decelerating": 40, "steady": 100}
    assert st["sector_counts"] == {str(i): 25 for i in range(1, 9)}


def test_slow_frames_excluded_from_turning() -> None:
    v = np.array([[[2.0, 0, 0]], [[0.1, 0, 0]], [[0.0, 0, 0]]])
    a = np.array([[[0, 1.0, 0]], [[0, 1.0, 0]], [[0, 1.0, 0]]])
    kap = turning_intensity(v, a)
    assert kap[0, 0] == pytest.approx(1.0 / 4.0) and np.isnan(kap[1:]).all()
    pos = np.zeros((3, 1, 3))
    st = scenario_stats(pos, v, a, 10.0, np.zeros(3), np.ones(3))
    assert st["turning_intensity_inv_m"] == {"mean": pytest.approx(0.25), "std": 0.0}
    assert np.isnan(st["inter_uav_distance_m"]["mean"])  # one UAV: no pairs
    with pytest.raises(ValueError):
        scenario_stats(pos, v, a, 10.0, np.zeros(2), np.ones(3))


def test_paper_table_is_consistent() -> None:
    assert SCENARIO_NAMES == ("U1-Dense", "U2-Sparse", "L1-Indoor", "F1-Large", "F2-Complex", "R1-Open")
    # the table sums to 8,000 frames although the paper's text says 7,900; we keep the table
    assert sum(r["frames"] for r in PAPER_TABLE.values()) == 8000
    for row in PAPER_TABLE.values():
        assert sum(row["intention_counts"].values()) == row["frames"]
        assert sum(row["sector_counts"].values()) == row["frames"]
    assert PAPER_TABLE["L1-Indoor"]["inter_uav_distance_m"] == {"mean": 1.30, "std": 0.15}
    assert PAPER_TABLE["R1-Open"]["speed_mps"] == {"mean": 5.60, "std": 0.90}


def test_compare_and_format() -> None:
    ours = copy.deepcopy(PAPER_TABLE["U1-Dense"])
    rows = compare_to_paper("U1-Dense", ours)
    assert all(r["rel_diff"] == pytest.approx(0.0) for r in rows)
    ours["speed_mps"]["mean"] = 3.52
    ours["intention_counts"]["steady"] = 396
    by_q = {r["quantity"]: r for r in compare_to_paper("U1-Dense", ours)}
    assert by_q["speed_mps.mean"]["rel_diff"] == pytest.approx(0.10)
    assert by_q["intention.steady"]["rel_diff"] == pytest.approx(0.10)
    assert {"frames", "turning_intensity_inv_m.std", "intention_share.accelerating", "sector.8"} <= set(by_q)
    with pytest.raises(KeyError):
        compare_to_paper("nope", ours)
    text = format_table({"U1-Dense": ours, "R1-Open": PAPER_TABLE["R1-Open"], "mine": ours})
    lines = text.splitlines()
    assert "U1-Dense" in lines[0] and "R1-Open" in lines[0] and "mine" in lines[0]
    speed = next(ln for ln in lines if ln.startswith("Speed (m/s)"))
    assert "3.52±0.60" in speed and "3.20±0.60" in speed and "+10%" in speed
    assert any(ln.startswith("Target sector #8") for ln in lines)
