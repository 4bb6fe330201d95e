"""The L1-adaptive estimate ``l1``: convergence to a constant disturbance, equality with the literal state
predictor + adaptation law + C(s) on velocities, stability check, registry."""

from __future__ import annotations

import numpy as np
import pytest

from swarmrt.residual import NO_CHECKPOINT, make_residual
from swarmrt.residual.l1 import L1Residual

DT, T, M, G = 0.05, 8, 1.3, 9.81


def _track(delta: np.ndarray, seed: int = 0) -> np.ndarray:
    """hist (1, K, 15) of a point mass m_bar v' = u + m_bar g - Delta with random u, observed Delta rows."""
    rng = np.random.default_rng(seed)
    K = len(delta)
    u = rng.normal(0, 1, (K, 3)) + [0, 0, M * G]
    v = np.zeros((K + 1, 3))
    for k in range(K):
        v[k + 1] = v[k] + DT * (u[k] + M * np.array([0, 0, -G]) - delta[k]) / M
    a = np.diff(v, axis=0) / DT
    p = np.cumsum(v[:-1] * DT, axis=0)
    obs = u + M * np.array([0, 0, -G]) - M * a  # = delta up to rounding
    return np.concatenate([p, v[:-1], a, u, obs], axis=1)[None]


def test_converges_to_a_constant_disturbance_after_a_step():
    m = L1Residual(T, history=40)
    d = np.zeros((40, 3))
    d[5:] = [1.5, -0.8, 3.0]
    mean, std = m.forecast(_track(d), np.zeros((1, T, 6)))
    np.testing.assert_allclose(mean[0], np.tile([1.5, -0.8, 3.0], (T, 1)), atol=2e-3)
    assert not std.any()
    early = L1Residual(T, history=8).estimate(_track(d)[:, :8])  # 3 ticks after the step: not there yet
    assert np.all(np.abs(early[0] - [1.5, -0.8, 3.0]) > 0.05)


def test_equals_the_literal_velocity_predictor():
    """m_bar v_hat' = u + m_bar g - sigma + A_s m_bar (v_hat - v), sigma' = gamma m_bar (v_hat - v), C(s)."""
    d = np.random.default_rng(1).normal(0, 1, (40, 3)) + [0.5, 0, 1]
    h = _track(d, seed=1)[0]
    m = L1Residual(T, history=40)
    v, u = h[:, 3:6], h[:, 9:12]
    v_next = v + DT * h[:, 6:9]
    v_hat, sigma, y = v[0].copy(), h[0, 12:15].copy(), h[0, 12:15].copy()
    for k in range(40):
        v_hat = v_hat + DT * ((u[k] + M * np.array([0, 0, -G]) - sigma) / M - m.a_s * (v_hat - v[k]))
        sigma = sigma + DT * m.gamma * M * (v_hat - v_next[k])
        y = y + m.alpha * (sigma - y)
    np.testing.assert_allclose(m.estimate(h[None])[0], y, rtol=1e-9, atol=1e-9)


def test_unstable_adaptation_is_refused_and_registry():
    with pytest.raises(ValueError, match="unstable"):
        L1Residual(T, adapt_hz=4.0)
    assert "l1" in NO_CHECKPOINT
    m = make_residual("l1", horizon=8)
    assert (m.name, m.horizon, m.history) == ("l1", 8, 40)
