"""Tests for swarmrt.scenarios: layouts, centre trajectories, swap maneuver, registry."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from swarmrt.scenarios import (
    SCENARIOS,
    Circle,
    FormationReference,
    Hover,
    Lemniscate,
    Line,
    Swap,
    formation_offsets,
    grid_offsets,
    make_scenario,
    polygon_offsets,
    triangle_offsets,
)


@pytest.mark.parametrize("d", [0.8, 1.2])
def test_triangle_sides(d: float) -> None:
    o = triangle_offsets(d)
    assert o.shape == (3, 3)
    for i, j in itertools.combinations(range(3), 2):
        assert np.linalg.norm(o[i] - o[j]) == pytest.approx(d)
    np.testing.assert_allclose(o.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_array_equal(o[:, 2], 0.0)


@pytest.mark.parametrize("m", [1, 2, 4, 5, 6])
def test_polygon_side(m: int) -> None:
    o = polygon_offsets(m, 1.0)
    assert o.shape == (m, 3)
    if m > 1:
        assert np.linalg.norm(o[0] - o[1]) == pytest.approx(1.0)
        np.testing.assert_allclose(o.mean(axis=0), 0.0, atol=1e-12)


@pytest.mark.parametrize("m", [7, 10, 30])
def test_grid_min_spacing(m: int) -> None:
    for o in (grid_offsets(m, 1.2), formation_offsets(m, 1.2)):
        d = np.linalg.norm(o[:, None] - o[None], axis=-1) + np.eye(m) * 1e9
        assert o.shape == (m, 3) and d.min() == pytest.approx(1.2)
        np.testing.assert_allclose(o.mean(axis=0), 0.0, atol=1e-12)


def _fd_check(ref: FormationReference, t: np.ndarray) -> None:
    h = 1e-5
    for i in range(ref.n_uav):
        r, rp, rm = ref.ref(i, t), ref.ref(i, t + h), ref.ref(i, t - h)
        np.testing.assert_allclose(r[:, 3:], (rp[:, :3] - rm[:, :3]) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(ref.acc(i, t), (rp[:, 3:] - rm[:, 3:]) / (2 * h), atol=1e-4)


@pytest.mark.parametrize(
    "centre", [Hover(), Line((3.0, -1.0, 0.5)), Circle(10.0, 8.0, 2.0, phase=0.3), Lemniscate(8.0, 15.0, 3.0)]
)
def test_reference_derivatives(centre) -> None:
    ref = FormationReference(centre, triangle_offsets(1.2))
    _fd_check(ref, np.linspace(0.013, 19.7, 200))


def test_circle_speed() -> None:
    _, v, a = Circle(20.0, 8.0, 2.0)(np.linspace(0, 10, 50))
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 8.0)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 8.0**2 / 20.0)


def test_swap_exchanges_slots() -> None:
    off = triangle_offsets(1.2)
    ref = FormationReference(Hover((1.0, 2.0, 3.0)), off, swap=(0, 1, 2.0, 4.0))
    t = np.linspace(0.0, 10.0, 2001)
    p, v, a = ref.ref_all(t)
    c = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(p[0, 0], c + off[0])
    np.testing.assert_allclose(p[-1, 0], c + off[1])
    np.testing.assert_allclose(p[-1, 1], c + off[0])
    np.testing.assert_allclose(p[:, 2], np.broadcast_to(c + off[2], p[:, 2].shape))
    assert np.all(np.isfinite(v)) and np.abs(v).max() < 1.0 and np.all(np.isfinite(a))
    gap = np.linalg.norm(p[:, 0] - p[:, 1], axis=1)
    assert gap.min() < 1e-6  # straight-line swap: they meet halfway (t = 4 s)
    assert t[np.argmin(gap)] == pytest.approx(4.0)
    np.testing.assert_allclose(v[[0, -1]], 0.0)  # starts and ends at rest
    _fd_check(ref, np.linspace(0.01, 9.99, 300))
    np.testing.assert_allclose(ref.d_ref(), ref.d_ref(9.0))
    assert ref.d_ref(4.0)[0, 1] == pytest.approx(0.0, abs=1e-9)


def test_multiple_swaps_and_validation() -> None:
    off = polygon_offsets(4, 1.0)
    ref = FormationReference(Circle(), off, swap=[Swap(0, 1, 1.0, 2.0), (1, 2, 2.0, 2.0)])
    o, _, _ = ref.slot_offsets(np.array([10.0]))
    np.testing.assert_allclose(o[0], off[[1, 2, 0, 3]], atol=1e-12)
    _fd_check(ref, np.linspace(0.01, 6.0, 300))
    with pytest.raises(ValueError):
        FormationReference(Hover(), off, swap=(0, 0, 1.0, 1.0))
    with pytest.raises(ValueError):
        FormationReference(Hover(), off, swap=(0, 7, 1.0, 1.0))


def test_registry() -> None:
    for name in ("triangle-hover", "triangle-circle", "triangle-swap"):
        assert name in SCENARIOS
    from swarmrt.scenarios.leader import REPLAYS, real_data_dir

    replay_data = (real_data_dir() / next(iter(REPLAYS.values())).path).is_file()
    for name, factory in SCENARIOS.items():
        if (
            name == "triangle-replay" and not replay_data
        ):  # a real recording, absent in CI (tests/unit/test_follow.py)
            with pytest.raises(ValueError, match="not found"):
                factory()
            continue
        sc = factory()
        x0 = sc.x0()
        assert x0.shape == (sc.n_uav, 6) and sc.name == name and sc.duration > 0
        np.testing.assert_allclose(x0, np.stack([sc.reference.ref(i, 0.0)[0] for i in range(sc.n_uav)]))
    sc = make_scenario("triangle-circle", speed=10.0, d_ref=0.8)
    assert np.linalg.norm(sc.x0()[0, 3:]) == pytest.approx(10.0) and sc.d_ref == 0.8
    assert make_scenario("grid-circle", n_uav=30).n_uav == 30
    with pytest.raises(KeyError, match="triangle-hover"):
        make_scenario("nope")
    with pytest.raises(TypeError, match="bogus"):
        make_scenario("triangle-hover", bogus=1.0)


@pytest.mark.parametrize("m", [3, 7])
def test_polygon_circle_swap(m: int) -> None:
    """The ``bench nmpc`` scenario: an M-gon of side 1.5 on a circle, UAVs 0 and 1 swapping at 4-7 s, 11-14 s."""
    sc = make_scenario("polygon-circle-swap", n_uav=m)
    ref = sc.reference
    assert sc.n_uav == m and sc.d_ref == 1.5
    np.testing.assert_allclose(ref.offsets, polygon_offsets(m, 1.5))  # an M-gon also for M > 6
    t = np.array([0.0, 4.0, 5.5, 7.0, 9.0, 11.0, 14.0, 17.0])
    cp, cv, _ = Circle(8.0, 3.0, 2.0)(t)
    p, v, _ = ref.ref_all(t)
    others = slice(2, m)
    np.testing.assert_allclose(p[:, others], cp[:, None] + ref.offsets[others], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(cv, axis=1), 3.0)
    slots = {0.0: (0, 1), 4.0: (0, 1), 7.0: (1, 0), 9.0: (1, 0), 11.0: (1, 0), 14.0: (0, 1), 17.0: (0, 1)}
    for k, tk in enumerate(t):
        if tk in slots:
            a, b = slots[tk]
            np.testing.assert_allclose(p[k, 0], cp[k] + ref.offsets[a], atol=1e-12)
            np.testing.assert_allclose(p[k, 1], cp[k] + ref.offsets[b], atol=1e-12)
    np.testing.assert_allclose(p[2, 0], p[2, 1], atol=1e-12)  # halfway through: the references meet
    assert make_scenario("polygon-circle-swap", t_start2=-1.0).reference.swaps[0].t_start == 4.0
    assert len(make_scenario("polygon-circle-swap", t_start2=-1.0).reference.swaps) == 1
    with pytest.raises(ValueError, match="overlaps"):
        make_scenario("polygon-circle-swap", t_start2=6.0)


def test_polygon_circle_swap_from_run_config() -> None:
    from swarmrt.config import load_config

    cfg = load_config(None, ["scenario.name=polygon-circle-swap", "scenario.params.n_uav=7"])
    assert cfg.n_uav == 7 and cfg.agent.max_neighbours is None  # every agent keeps all 6 others
