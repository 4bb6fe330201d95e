"""Tests for the inter-UAV downwash effect (sim.disturbances.Downwash) and its use by the world."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from sim.disturbances import Disturbances, Downwash
from sim.world import World
from swarmrt.config.disturbances import DisturbanceConfig, DownwashConfig
from swarmrt.dynamics import PointMassParams

OFF = {"mass": {"enabled": False}, "drag": {"enabled": False}, "wind": {"enabled": False},
       "noise": {"enabled": False}}  # fmt: skip
CFG = DownwashConfig(enabled=True, amplitude=2.0, width=0.6, height=1.0)


def _f(pos: list[list[float]], cfg: DownwashConfig = CFG) -> np.ndarray:
    p = np.array(pos, dtype=float)
    z = np.zeros_like(p)
    return Downwash(cfg).force(0.0, p, z, z)


def test_only_below_a_close_neighbour() -> None:
    f = _f([[0, 0, 1.0], [0, 0, 1.5]])  # UAV 1 directly above UAV 0
    assert f[0, 2] == pytest.approx(-2.0 / (1.0 + 0.5**2) * (1.0 - np.exp(-25.0)))
    np.testing.assert_array_equal(f[1], 0.0)  # the upper one feels nothing
    np.testing.assert_array_equal(f[0, :2], 0.0)  # no repulsion by default
    np.testing.assert_array_equal(_f([[0, 0, 1.0], [0.3, 0, 1.0]]), 0.0)  # side by side: dz = 0
    assert abs(_f([[0, 0, 1.0], [5.0, 0, 1.5]])[0, 2]) < 1e-20  # far apart horizontally


def test_grows_with_proximity_and_sums() -> None:
    horiz = [abs(_f([[0, 0, 1.0], [r, 0, 1.5]])[0, 2]) for r in (1.0, 0.6, 0.3, 0.0)]
    vert = [abs(_f([[0, 0, 1.0], [0.2, 0, 1.0 + dz]])[0, 2]) for dz in (2.0, 1.0, 0.5, 0.3)]
    assert np.all(np.diff(horiz) > 0) and np.all(np.diff(vert) > 0)
    assert horiz[0] == pytest.approx(2.0 / 1.25 * np.exp(-((1.0 / 0.6) ** 2)), rel=1e-9)


def test_continuous_at_equal_height() -> None:
    # side by side, one a hair higher: (almost) no push, and it vanishes as dz -> 0+
    tiny = [abs(_f([[0, 0, 1.0], [0.5, 0, 1.0 + dz]])[0, 2]) for dz in (0.05, 0.01, 1e-3)]
    assert np.all(np.diff(tiny) < 0) and tiny[-1] < 1e-3 * CFG.amplitude
    two = _f([[0, 0, 1.0], [0, 0, 1.5], [0.3, 0, 2.0]])
    one_a, one_b = _f([[0, 0, 1.0], [0, 0, 1.5]]), _f([[0, 0, 1.0], [0.3, 0, 2.0]])
    assert two[0, 2] == pytest.approx(one_a[0, 2] + one_b[0, 2])  # superposition
    assert two[1, 2] < 0 and two[2, 2] == 0.0


def test_repulsion_pushes_apart() -> None:
    cfg = DownwashConfig(enabled=True, amplitude=0.0, repulsion=1.0, repulsion_width=0.5)
    f = _f([[0, 0, 1.0], [0.4, 0, 1.0]], cfg)
    assert f[0, 0] < 0 < f[1, 0] and f[0, 0] == pytest.approx(-np.exp(-((0.4 / 0.5) ** 2)))
    np.testing.assert_allclose(f[:, 1:], 0.0)
    np.testing.assert_array_equal(_f([[0, 0, 1.0], [0, 0, 1.5]], cfg)[:, :2], 0.0)  # stacked: no direction


def test_config_switch_and_validation() -> None:
    assert DisturbanceConfig().downwash.enabled is False  # the moderate preset is unchanged
    assert DisturbanceConfig.none().downwash.enabled is False
    off = Disturbances(DisturbanceConfig.model_validate(OFF), 2, 1.0, 0)
    assert not off.active
    p = np.array([[0, 0, 1.0], [0, 0, 1.5]])
    z = np.zeros((2, 3))
    np.testing.assert_array_equal(off.force(0.0, p, z, z), 0.0)
    on = Disturbances(DisturbanceConfig.model_validate({**OFF, "downwash": {"enabled": True}}), 2, 1.0, 0)
    assert on.active and on.state_dependent and not on.constant_over_tick
    assert on.force(0.0, p, z, z)[0, 2] < 0
    with pytest.raises(ValidationError, match="bogus"):
        DisturbanceConfig.model_validate({"downwash": {"bogus": 1}})
    with pytest.raises(ValidationError):
        DisturbanceConfig.model_validate({"downwash": {"width": 0.0}})


def test_world_residual_picks_it_up() -> None:
    params = PointMassParams(mass=1.0, g0=9.81)
    x0 = np.array([[0, 0, 1.0, 0, 0, 0], [0, 0, 1.5, 0, 0, 0], [3.0, 0, 1.0, 0, 0, 0]])
    cfg = DisturbanceConfig.model_validate({**OFF, "downwash": {"enabled": True}})
    w = World(params, cfg, n_uav=3, dt=0.05, substeps=10, seed=0, x0=x0)
    w.step(np.tile(params.hover_force(), (3, 1)))
    r = w.last_residual  # residual = -F for a true mass equal to the nominal one
    assert r[0, 2] == pytest.approx(2.0 / 1.25, rel=1e-3)
    np.testing.assert_allclose(r[1:], 0.0, atol=1e-9)  # UAV 2 is 3 m away: exp(-25)
    assert w.state[0, 2] < 1.0 and w.state[1, 2] == pytest.approx(1.5)
