"""Neighbour trajectory predictors. ``make_predictor(name)``; the learned ones (later) import torch lazily.

Interface: ``predict(t_hist (H,), p_hist (H, 3), t_query (K,)) -> (K, 3)`` positions [m] at absolute times.
"""

from __future__ import annotations

import numpy as np


class ConstantVelocityPredictor:
    """Constant velocity from the last two observations (holds the position with a single one)."""

    name = "cv"

    def predict(self, t_hist: np.ndarray, p_hist: np.ndarray, t_query: np.ndarray) -> np.ndarray:
        t_hist, p_hist = np.asarray(t_hist, float), np.asarray(p_hist, float)
        t_query = np.asarray(t_query, float).reshape(-1)
        if t_hist.size == 0:
            raise ValueError("ConstantVelocityPredictor needs at least one observation")
        v = np.zeros(3)
        if t_hist.size >= 2 and t_hist[-1] > t_hist[-2]:
            v = (p_hist[-1] - p_hist[-2]) / (t_hist[-1] - t_hist[-2])
        return p_hist[-1] + np.outer(t_query - t_hist[-1], v)


def make_predictor(name: str, ckpt: str | None = None):
    """``"cv"`` or ``"learned"`` (a trained checkpoint from ``swarmrt train predictor``; imports torch)."""
    if name == "cv":
        return ConstantVelocityPredictor()
    if name == "learned":
        if not ckpt:
            raise ValueError(
                "agent.predictor is 'learned': set agent.predictor_ckpt to a predictor checkpoint"
            )
        from swarmrt.predictor.neighbour import LearnedNeighbourPredictor

        return LearnedNeighbourPredictor(ckpt)
    raise ValueError(f"agent.predictor: unknown predictor {name!r} (available: cv, learned)")
