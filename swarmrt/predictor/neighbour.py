"""A trained window predictor behind the agent's neighbour-predictor interface.

Agent interface (:mod:`swarmrt.predictor`): ``predict(t_hist (H,), p_hist (H, 3), t_query (K,)) -> (K, 3)``
positions [m] at absolute times [s]. The agent's history of a neighbour is the first sample of each plan it
received (20 Hz, irregular under loss). ``LearnedNeighbourPredictor`` resamples it by linear interpolation to
the model's 8 frames at its training rate (10 Hz: ``t_last - 0.7 s .. t_last``), predicts 12 frames
(``t_last + 0.1 .. 1.2 s``), and interpolates those at ``t_query`` (the last observation at ``t_last`` itself).
It falls back to constant velocity when the history spans less than the 8 frames or a query lies outside
the predicted 1.2 s; ``fallbacks`` counts those calls. One neighbour per call (a scene of one agent), so the
interaction pooling sees only that neighbour.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmrt.predictor import FORECAST_RATE_HZ, ConstantVelocityPredictor, forecast_times
from swarmrt.trajectory import Trajectory4D


class LearnedNeighbourPredictor:
    name = "learned"

    def __init__(self, ckpt: str | Path) -> None:
        from swarmrt.predictor.methods import load_one

        self.model = load_one(ckpt)
        self.rate = float(getattr(self.model, "rate", 0.0) or 10.0)
        self.obs = 8
        self.cv = ConstantVelocityPredictor()
        self.fallbacks = 0

    def predict(self, t_hist: np.ndarray, p_hist: np.ndarray, t_query: np.ndarray) -> np.ndarray:
        t_hist, p_hist = np.asarray(t_hist, float).reshape(-1), np.asarray(p_hist, float).reshape(-1, 3)
        t_query = np.asarray(t_query, float).reshape(-1)
        span = (self.obs - 1) / self.rate
        horizon = 12 / self.rate
        t_last = t_hist[-1] if t_hist.size else np.nan
        if (
            t_hist.size < 2
            or t_hist[-1] - t_hist[0] < span - 1e-9
            or np.any(t_query < t_last - 1e-9)
            or np.any(t_query > t_last + horizon + 1e-9)
        ):
            self.fallbacks += 1
            return self.cv.predict(t_hist, p_hist, t_query)
        grid = t_last - span + np.arange(self.obs) / self.rate
        past = np.stack([np.interp(grid, t_hist, p_hist[:, a]) for a in range(3)], axis=1)
        fut = self.model.predict(past[None, None], np.ones((1, 1), bool), self.rate)[0, 0]  # (12, 3)
        tf = np.concatenate([[t_last], t_last + np.arange(1, 13) / self.rate])
        pf = np.vstack([past[-1:], fut])
        return np.stack([np.interp(t_query, tf, pf[:, a]) for a in range(3)], axis=1)

    def forecast(self, t_hist: np.ndarray, p_hist: np.ndarray) -> Trajectory4D:
        """The model's 12 frames after the last observation, as a trajectory from it (CV on a short history)."""
        t_hist = np.asarray(t_hist, float).reshape(-1)
        tf = forecast_times(float(t_hist[-1]))
        pos = self.predict(t_hist, p_hist, tf)
        vel = np.vstack([np.diff(pos, axis=0) * FORECAST_RATE_HZ, np.zeros((1, 3))])
        vel[-1] = vel[-2]
        return Trajectory4D.uniform(float(tf[0]), 1.0 / FORECAST_RATE_HZ, pos, vel)
