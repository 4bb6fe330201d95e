"""Tests for sim.world.World: nominal equivalence, determinism, residual semantics."""

from __future__ import annotations

import numpy as np
import pytest

from sim.world import SensorNoiseConfig, World
from swarmrt.config.disturbances import DisturbanceConfig
from swarmrt.dynamics import PointMassParams, step_np

P = PointMassParams(mass=1.4, g0=9.81)
OFF = {
    "mass": {"enabled": False},
    "drag": {"enabled": False},
    "wind": {"enabled": False},
    "noise": {"enabled": False},
}


def _only(**kw: dict) -> DisturbanceConfig:
    return DisturbanceConfig.model_validate({**OFF, **kw})


def _inputs(rng: np.random.Generator, n: int, m: int) -> np.ndarray:
    return P.hover_force() + rng.normal(0.0, 2.0, (n, m, 3))


def _x0(rng: np.random.Generator, m: int) -> np.ndarray:
    return np.concatenate([rng.normal(0, 3, (m, 3)), rng.normal(0, 2, (m, 3))], axis=1)


def test_none_equals_nominal_step_np() -> None:
    rng = np.random.default_rng(0)
    x = _x0(rng, 4)
    w = World(P, "none", n_uav=4, dt=0.05, substeps=10, seed=5, x0=x)
    for u in _inputs(rng, 500, 4):
        x = step_np(P, x, u, np.zeros(3), 0.05)
        w.step(u)
        np.testing.assert_allclose(w.state, x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(w.last_residual, 0.0, atol=1e-12)
    assert w.k == 500 and w.t == pytest.approx(25.0)


def test_nominal_equivalence_through_rk4_path() -> None:
    # drag with k = 0 forces the RK4 substep path; constant acceleration must still be exact.
    rng = np.random.default_rng(1)
    x = _x0(rng, 3)
    w = World(P, _only(drag={"k": 0.0}), n_uav=3, x0=x)
    for u in _inputs(rng, 200, 3):
        x = step_np(P, x, u, np.zeros(3), 0.05)
        w.step(u)
    np.testing.assert_allclose(w.state, x, atol=1e-9)
    np.testing.assert_allclose(w.last_residual, 0.0, atol=1e-10)


def _run(seed: int, cfg: DisturbanceConfig | str = "moderate", n: int = 100) -> np.ndarray:
    rng = np.random.default_rng(42)
    w = World(
        P,
        cfg,
        n_uav=3,
        seed=seed,
        x0=_x0(rng, 3),
        sensor=SensorNoiseConfig(enabled=True, pos_std=0.01, vel_std=0.02),
    )
    out = []
    for u in _inputs(rng, n, 3):
        w.step(u)
        out.append(np.concatenate([w.state, w.measured_state, w.last_residual], axis=1))
    return np.array(out)


def test_determinism() -> None:
    a, b, c = _run(3), _run(3), _run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_residual_mass_mismatch_analytic() -> None:
    e, gain = 0.08, 0.95
    rng = np.random.default_rng(2)
    w = World(P, _only(mass={"mass_error": e, "thrust_gain": gain}), n_uav=2, x0=_x0(rng, 2))
    for u in _inputs(rng, 50, 2):
        w.step(u)
        np.testing.assert_allclose(w.last_residual, u * (1.0 - gain / (1.0 + e)), atol=1e-10)
    np.testing.assert_allclose(w.true_mass, P.mass * (1 + e))


def test_residual_drag_is_k_times_velocity() -> None:
    k = np.array([0.1, 0.2, 0.3])
    rng = np.random.default_rng(3)
    w = World(P, _only(drag={"k": k.tolist()}), n_uav=3, x0=_x0(rng, 3))
    for u in _inputs(rng, 50, 3):
        x_prev = w.state
        w.step(u)
        v_mean = (w.state[:, 0:3] - x_prev[:, 0:3]) / w.dt  # exact time-average of v over the period
        np.testing.assert_allclose(w.last_residual, k * v_mean, atol=1e-9)
        np.testing.assert_allclose(w.last_residual, k * 0.5 * (x_prev[:, 3:] + w.state[:, 3:]), atol=1e-4)
        np.testing.assert_allclose(w.acc, (w.state[:, 3:6] - x_prev[:, 3:6]) / w.dt, atol=1e-12)


def test_wind_pushes_at_rest() -> None:
    cfg = DisturbanceConfig.model_validate(
        {**OFF, "drag": {"k": 0.2}, "wind": {"mean": [2.0, 0, 0], "sigma": 0.0}}
    )
    w = World(P, cfg, n_uav=1, x0=np.zeros((1, 6)))
    w.step(P.hover_force()[None])
    # residual = -k (w - v): a headwind in +x is a negative residual (pushes forward).
    np.testing.assert_allclose(w.last_residual[0, 0], -0.2 * (2.0 - w.state[0, 0] / w.dt), atol=1e-9)
    np.testing.assert_allclose(w.wind_velocity, [[2.0, 0.0, 0.0]])


def test_bad_inputs() -> None:
    w = World(P, "none", n_uav=2)
    with pytest.raises(ValueError):
        w.step(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        w.step(np.full((2, 3), np.nan))
    with pytest.raises(ValueError):
        World(P, "none", n_uav=2, x0=np.zeros((3, 6)))
    np.testing.assert_array_equal(w.measured_state, w.state)
