"""Neighbour trajectory predictors behind :class:`NeighbourPredictor`. ``make_predictor(name)``; the learned
one imports torch lazily.

The agent calls a predictor only where its forecast is used: for a neighbour whose latest plan is stale
(lost or late plans), and then takes the whole forecast (``FORECAST_FRAMES`` frames at ``FORECAST_RATE_HZ``,
1.2 s) as that neighbour's trajectory over the NMPC horizon. Calling it for every neighbour every tick and
keeping one point of it, as the first version did, cost 10 % of a 6-neighbour tick for nothing.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from swarmrt.trajectory import Trajectory4D

FORECAST_FRAMES = 12  # future frames of a forecast (the learned model's output)
FORECAST_RATE_HZ = 10.0  # their rate


@runtime_checkable
class NeighbourPredictor(Protocol):
    """What the agent needs of a neighbour predictor.

    ``forecast(t_hist (H,), p_hist (H, 3))``: the neighbour's future from its observed history (times [s]
    strictly increasing on the swarm clock, positions [m] ENU; H >= 1) as a :class:`Trajectory4D` whose first
    sample is the last observation ``(t_hist[-1], p_hist[-1])``, followed by ``FORECAST_FRAMES`` frames at
    ``FORECAST_RATE_HZ``. ``predict(t_hist, p_hist, t_query (K,)) -> (K, 3)``: positions at given times.
    """

    name: str

    def forecast(self, t_hist: np.ndarray, p_hist: np.ndarray) -> Trajectory4D: ...

    def predict(self, t_hist: np.ndarray, p_hist: np.ndarray, t_query: np.ndarray) -> np.ndarray: ...


def forecast_times(t_last: float) -> np.ndarray:
    """(FORECAST_FRAMES + 1,) times [s] of a forecast from the last observation at ``t_last``."""
    return t_last + np.arange(FORECAST_FRAMES + 1) / FORECAST_RATE_HZ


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

    def forecast(self, t_hist: np.ndarray, p_hist: np.ndarray) -> Trajectory4D:
        t_hist = np.asarray(t_hist, float).reshape(-1)
        tf = forecast_times(float(t_hist[-1]))
        pos = self.predict(t_hist, p_hist, tf)
        vel = np.tile((pos[1] - pos[0]) * FORECAST_RATE_HZ, (tf.size, 1))
        return Trajectory4D.uniform(float(tf[0]), 1.0 / FORECAST_RATE_HZ, pos, vel)


def make_predictor(name: str, ckpt: str | None = None) -> NeighbourPredictor:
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
