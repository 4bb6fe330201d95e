"""Tests for sim.disturbances: configs, presets, OU gust statistics, noise, seeding."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from sim.disturbances import Disturbances, GustWind
from swarmrt.config.disturbances import DisturbanceConfig, WindConfig


def test_presets_and_defaults() -> None:
    cfg = DisturbanceConfig()
    assert cfg.mass.mass_error == 0.05 and cfg.drag.k == (0.1, 0.1, 0.1)
    assert cfg.wind.mean == (1.0, 0.0, 0.0) and cfg.wind.sigma == (0.5,) * 3 and cfg.wind.tau == 2.0
    assert cfg.noise.std == (0.2,) * 3
    none = DisturbanceConfig.preset("none")
    d = Disturbances(none, 4, 1.3, 0)
    assert not d.active and d.constant_over_tick
    np.testing.assert_array_equal(d.true_mass, np.full(4, 1.3))
    z = np.zeros((4, 3))
    np.testing.assert_array_equal(d.force(0.0, z, z + 3.0, z + 1.0), z)
    with pytest.raises(ValueError, match="unknown disturbance preset"):
        DisturbanceConfig.preset("bogus")


def test_unknown_key_is_named() -> None:
    with pytest.raises(ValidationError, match="bogus_key"):
        DisturbanceConfig.model_validate({"drag": {"k": 0.1, "bogus_key": 1}})
    with pytest.raises(ValidationError, match="wnd"):
        DisturbanceConfig.model_validate({"wnd": {}})


def test_scalar_broadcast_and_validation() -> None:
    cfg = DisturbanceConfig.model_validate({"drag": {"k": 0.3}, "noise": {"std": [0.1, 0.2, 0.3]}})
    assert cfg.drag.k == (0.3, 0.3, 0.3) and cfg.noise.std == (0.1, 0.2, 0.3)
    with pytest.raises(ValidationError):
        DisturbanceConfig.model_validate({"drag": {"k": -1.0}})
    with pytest.raises(ValidationError, match="drag.enabled"):
        DisturbanceConfig.model_validate({"drag": {"enabled": False}})


def test_mass_mismatch_and_thrust_gain() -> None:
    cfg = DisturbanceConfig.model_validate(
        {
            "mass": {"mass_error": 0.1, "thrust_gain": 0.9},
            "drag": {"enabled": False},
            "wind": {"enabled": False},
            "noise": {"enabled": False},
        }
    )
    d = Disturbances(cfg, 2, 2.0, 0)
    np.testing.assert_allclose(d.true_mass, [2.2, 2.2])
    u = np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 10.0]])
    np.testing.assert_allclose(d.force(0.0, np.zeros((2, 3)), np.zeros((2, 3)), u), -0.1 * u)
    assert d.constant_over_tick


def test_ou_stationary_std_and_correlation() -> None:
    cfg = WindConfig(mean=(1.0, -2.0, 0.0), sigma=(0.5, 0.2, 1.0), tau=0.5, shared=False)
    gw = GustWind(cfg, 50, np.random.default_rng(3))
    h, n = 0.05, 4000
    samples = np.empty((n, 50, 3))
    for k in range(n):
        gw.advance(h)
        samples[k] = gw.velocity
    g = samples - np.array(cfg.mean)
    np.testing.assert_allclose(g.reshape(-1, 3).std(axis=0), cfg.sigma, rtol=0.03)
    np.testing.assert_allclose(g.reshape(-1, 3).mean(axis=0), 0.0, atol=0.03)
    lag = 10  # exact OU autocorrelation exp(-lag h / tau)
    rho = np.mean(g[lag:] * g[:-lag], axis=(0, 1)) / np.mean(g * g, axis=(0, 1))
    np.testing.assert_allclose(rho, np.exp(-lag * h / cfg.tau), atol=0.03)


def test_shared_wind_is_uniform() -> None:
    d = Disturbances(DisturbanceConfig(), 5, 1.0, 7)
    d.advance(0.01)
    w = d.wind_velocity
    assert w.shape == (5, 3) and np.allclose(w, w[0])


def test_noise_resample_and_distribution() -> None:
    base = {"mass": {"enabled": False}, "drag": {"enabled": False}, "wind": {"enabled": False}}
    z = np.zeros((1000, 3))
    d = Disturbances(
        DisturbanceConfig.model_validate({**base, "noise": {"std": [0.1, 0.2, 0.4]}}), 1000, 1.0, 1
    )
    d.start_tick()
    f0 = d.force(0.0, z, z, z)
    d.advance(0.005)
    np.testing.assert_array_equal(d.force(0.0, z, z, z), f0)  # held over the tick
    d.start_tick()
    assert not np.array_equal(d.force(0.0, z, z, z), f0)
    np.testing.assert_allclose(f0.std(axis=0), [0.1, 0.2, 0.4], rtol=0.1)
    sub = DisturbanceConfig.model_validate({**base, "noise": {"resample": "substep"}})
    d = Disturbances(sub, 10, 1.0, 1)
    assert not d.constant_over_tick
    f0 = d.force(0.0, z[:10], z[:10], z[:10])
    d.advance(0.005)
    assert not np.array_equal(d.force(0.0, z[:10], z[:10], z[:10]), f0)
    cau = DisturbanceConfig.model_validate({**base, "noise": {"distribution": "cauchy", "clip": 5.0}})
    d = Disturbances(cau, 1000, 1.0, 2)
    f = d.force(0.0, z, z, z)
    assert np.abs(f).max() <= 5.0 and np.mean(np.abs(f) == 5.0) > 0.01


def test_seeded_streams_independent_of_other_effects() -> None:
    on = DisturbanceConfig()
    no_noise = DisturbanceConfig.model_validate({"noise": {"enabled": False}})
    a, b = Disturbances(on, 3, 1.0, 11), Disturbances(no_noise, 3, 1.0, 11)
    for _ in range(20):
        a.advance(0.005)
        b.advance(0.005)
    np.testing.assert_array_equal(a.wind_velocity, b.wind_velocity)
    c = Disturbances(on, 3, 1.0, 12)
    assert not np.array_equal(Disturbances(on, 3, 1.0, 11).wind_velocity, c.wind_velocity)


def test_cauchy_noise_requires_a_physical_bound():
    import pytest
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="clip"):
        DisturbanceConfig.model_validate({"noise": {"distribution": "cauchy"}})
