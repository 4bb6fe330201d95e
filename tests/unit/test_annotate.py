"""Tests for swarmrt.dataset.annotate on hand-made 10 Hz trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from swarmrt.dataset.annotate import (
    Intention,
    horizon_frames,
    speed_intention,
    swarm_annotations,
    target_sector,
)

RATE = 10.0


def _track(heading_deg: float, v0: float, a: float, k: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Straight track along ``heading_deg`` with speed v0 + a t; pos, vel (K, 3)."""
    t = np.arange(k) / RATE
    u = np.array([np.cos(np.radians(heading_deg)), np.sin(np.radians(heading_deg)), 0.0])
    s = v0 * t + 0.5 * a * t**2
    return np.array([0, 0, 2.0]) + s[:, None] * u, (v0 + a * t)[:, None] * u


def test_codes_and_horizon() -> None:
    assert (Intention.STEADY, Intention.ACCELERATING, Intention.DECELERATING) == (0, 1, 2)
    assert horizon_frames(10.0) == 10 and horizon_frames(20.0, 0.5) == 10 and horizon_frames(1.0, 0.1) == 1
    with pytest.raises(ValueError):
        horizon_frames(0.0)


@pytest.mark.parametrize(
    ("heading", "v0", "a", "intent", "sector"),
    [
        (0.0, 3.0, 0.0, Intention.STEADY, 1),  # east, constant speed
        (90.0, 1.0, 1.0, Intention.ACCELERATING, 3),  # north, speeding up
        (180.0, 8.0, -1.0, Intention.DECELERATING, 5),  # west, slowing down
        (-90.0, 2.0, 0.1, Intention.STEADY, 7),  # south, below the 0.2 m/s-per-second threshold
        (-45.0, 2.0, 0.0, Intention.STEADY, 8),  # south-east
        (135.0, 2.0, 0.5, Intention.ACCELERATING, 4),  # north-west
    ],
)
def test_straight_tracks(heading: float, v0: float, a: float, intent: int, sector: int) -> None:
    pos, vel = _track(heading, v0, a)
    i, s = speed_intention(pos, vel, RATE), target_sector(pos, vel, RATE)
    assert i.shape == s.shape == (60,) and i.dtype.kind == s.dtype.kind == "i"
    assert np.all(i == intent) and np.all(s == sector)
    np.testing.assert_array_equal(speed_intention(pos, None, RATE)[1:-1], i[1:-1])  # vel from pos


def test_sector_boundaries() -> None:
    # sector 1 = [-22.5, 22.5) deg, counter-clockwise
    for deg, sec in ((22.4, 1), (22.6, 2), (-22.4, 1), (-22.6, 8), (67.6, 3), (180.0, 5), (-157.6, 5)):
        pos, vel = _track(deg, 2.0, 0.0, k=20)
        assert target_sector(pos, vel, RATE)[0] == sec, deg


def test_phase_change_and_edges() -> None:
    # 3 s steady at 2 m/s east, then 3 s accelerating at 1 m/s^2
    t = np.arange(60) / RATE
    v = np.where(t < 3.0, 2.0, 2.0 + (t - 3.0))
    vel = np.stack([v, 0 * v, 0 * v], axis=1)
    pos = np.stack([np.concatenate([[0.0], np.cumsum(v[:-1] / RATE)]), 0 * v, 0 * v + 2.0], axis=1)
    i = speed_intention(pos, vel, RATE)
    assert np.all(i[:20] == Intention.STEADY)  # dv over the next 1 s < 0.2 m/s
    assert np.all(i[29:] == Intention.ACCELERATING)  # incl. the shrinking horizon at the end
    # at the end the horizon shrinks but the threshold scales with it: 1 m/s^2 stays "accelerating"
    assert i[-2] == Intention.ACCELERATING and i[-1] == i[-2]


def test_hover_holds_sector() -> None:
    pos, vel = _track(90.0, 2.0, 0.0, k=30)
    pos = np.concatenate([pos, np.repeat(pos[-1:], 20, axis=0)])  # then hover
    vel = np.concatenate([vel, np.zeros((20, 3))])
    s = target_sector(pos, vel, RATE)
    assert np.all(s == 3)  # hover frames hold the last heading
    assert np.all(target_sector(pos[-10:], vel[-10:], RATE) == 1)  # never moved: sector 1
    hover_then_go = np.concatenate([pos[-10:], pos[-1] + np.arange(1, 21)[:, None] * [-0.2, 0, 0]])
    s2 = target_sector(hover_then_go, None, RATE)
    assert np.all(s2 == 5)  # leading undefined frames take the first defined sector (west)


def test_swarm_centroid() -> None:
    pos, vel = _track(0.0, 1.0, 1.0)
    off = np.array([[0, 1.0, 0], [1.0, -1.0, 0], [-1.0, -1.0, 0]])
    i, s = swarm_annotations(pos[:, None] + off, np.repeat(vel[:, None], 3, axis=1), RATE)
    assert np.all(i == Intention.ACCELERATING) and np.all(s == 1)
    with pytest.raises(ValueError):
        swarm_annotations(pos, vel, RATE)
    with pytest.raises(ValueError):
        speed_intention(pos[:, :2], None, RATE)
