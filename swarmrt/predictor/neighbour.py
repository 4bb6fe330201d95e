"""Window predictors behind the agent's interfaces: a neighbour's forecast, and a leader-following reference.

Agent interface (:mod:`swarmrt.predictor`): ``predict(t_hist (H,), p_hist (H, 3), t_query (K,)) -> (K, 3)``
positions [m] at absolute times [s]. The agent's history of a neighbour is the first sample of each plan it
received (20 Hz, irregular under loss). :class:`WindowNeighbourPredictor` wraps any window predictor of
:mod:`swarmrt.predictor.methods` (``predict(past (B, A, 8, 3), mask (B, A), rate_hz) -> (B, A, 12, 3)``): it
resamples the history by linear interpolation to the model's 8 frames at its rate (10 Hz:
``t_last - 0.7 s .. t_last``), predicts 12 frames (``t_last + 0.1 .. 1.2 s``), and interpolates those at
``t_query`` (the last observation at ``t_last`` itself). It falls back to constant velocity when the history
spans less than the 8 frames or a query lies outside the predicted 1.2 s; ``fallbacks`` counts those calls.
One neighbour per call (a scene of one agent), so the interaction pooling sees only that neighbour.
:class:`LearnedNeighbourPredictor` is that wrapper around a checkpoint (``agent.predictor: learned``).

:class:`LeaderReference` (``agent.reference: predicted``, paper §III-A in the loop): a follower observes its
leader's track, predicts the next 12 frames with ``agent.reference_predictor``, keeps the frames at the key
steps 3/6/9/12 (:data:`~swarmrt.predictor.keypoints.KP_STEPS`) and interpolates them with PCHIP
(:func:`~swarmrt.predictor.keypoints.keypoints_to_state_reference`) from the last observation; ``oracle``
takes the key points from the leader's true path instead of a prediction.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from swarmrt.predictor import FORECAST_RATE_HZ, ConstantVelocityPredictor, forecast_times
from swarmrt.predictor.keypoints import KP_STEPS, keypoints_to_state_reference
from swarmrt.trajectory import Trajectory4D

REFERENCE_PREDICTORS = ("oracle", "cv", "ukf", "tcn", "ours", "ours-ddim")


class WindowNeighbourPredictor:
    """Any window predictor ``model`` (8 -> 12 frames) behind the agent's neighbour-predictor interface."""

    def __init__(self, model, name: str | None = None) -> None:
        self.model = model
        self.name = name or str(getattr(model, "name", "window"))
        self.rate = float(getattr(model, "rate", 0.0) or 10.0)
        self.obs = 8
        self.cv = ConstantVelocityPredictor()
        self.fallbacks = 0

    def frames(self, t_hist: np.ndarray, p_hist: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The model's forecast from a history t_hist (H,) [s], p_hist (H, 3) [m]: frame times (13,) [s] from
        ``t_last`` at the model's rate and positions (13, 3) [m] (row 0 the last observation); None when the
        history spans less than the model's 8 frames."""
        t_hist, p_hist = np.asarray(t_hist, float).reshape(-1), np.asarray(p_hist, float).reshape(-1, 3)
        span = (self.obs - 1) / self.rate
        if t_hist.size < 2 or t_hist[-1] - t_hist[0] < span - 1e-9:
            return None
        t_last = t_hist[-1]
        grid = t_last - span + np.arange(self.obs) / self.rate
        past = np.stack([np.interp(grid, t_hist, p_hist[:, a]) for a in range(3)], axis=1)
        fut = self.model.predict(past[None, None], np.ones((1, 1), bool), self.rate)[0, 0]  # (12, 3)
        return t_last + np.arange(13) / self.rate, np.vstack([past[-1:], fut])

    def predict(self, t_hist: np.ndarray, p_hist: np.ndarray, t_query: np.ndarray) -> np.ndarray:
        t_query = np.asarray(t_query, float).reshape(-1)
        t_last = float(np.asarray(t_hist, float).reshape(-1)[-1]) if np.size(t_hist) else np.nan
        inside = np.all(t_query >= t_last - 1e-9) and np.all(t_query <= t_last + 12 / self.rate + 1e-9)
        out = self.frames(t_hist, p_hist) if inside else None
        if out is None:
            self.fallbacks += 1
            return self.cv.predict(t_hist, p_hist, t_query)
        tf, pf = out
        return np.stack([np.interp(t_query, tf, pf[:, a]) for a in range(3)], axis=1)

    def forecast(self, t_hist: np.ndarray, p_hist: np.ndarray) -> Trajectory4D:
        """The model's 12 frames after the last observation, as a trajectory from it (CV on a short history)."""
        t_hist = np.asarray(t_hist, float).reshape(-1)
        tf = forecast_times(float(t_hist[-1]))
        pos = self.predict(t_hist, p_hist, tf)
        vel = np.vstack([np.diff(pos, axis=0) * FORECAST_RATE_HZ, np.zeros((1, 3))])
        vel[-1] = vel[-2]
        return Trajectory4D.uniform(float(tf[0]), 1.0 / FORECAST_RATE_HZ, pos, vel)


class LearnedNeighbourPredictor(WindowNeighbourPredictor):
    """A trained checkpoint (``swarmrt train predictor``) as the neighbour predictor."""

    def __init__(self, ckpt: str | Path) -> None:
        from swarmrt.predictor.methods import load_one

        super().__init__(load_one(ckpt), "learned")


def window_method(name: str):
    """A window predictor by its Table I name: ``cv``/``ukf`` (numpy), ``tcn``/``ours`` (the shipped
    ``<name>.pt``), ``ours-ddim`` (the shipped ``refiner.pt``: coarse ``ours`` + mean of its DDIM samples)."""
    from swarmrt.predictor import methods

    if name in ("cv", "ukf"):
        from swarmrt.predictor.classical import make_classical

        return make_classical(name)
    if name in ("tcn", "ours"):
        return methods.load_one(methods.CKPT_DIR / f"{name}.pt")
    if name == "ours-ddim":
        return methods.load_checkpoint_specs([f"refiner={methods.CKPT_DIR / 'refiner.pt'}"])["ours-ddim"]
    raise ValueError(
        f"agent.reference_predictor: unknown {name!r} (available: {', '.join(REFERENCE_PREDICTORS)})"
    )


class LeaderReference:
    """A follower's view of its leader: key points of the leader's next 12 frames, their PCHIP trajectory.

    ``method``: one of :data:`REFERENCE_PREDICTORS`. ``truth(times (K,)) -> (K, 6)``: the leader's true path
    (pos, vel), used only by ``oracle``. Until the history spans the model's 8 frames (the first 0.7 s) every
    method but ``oracle`` falls back to constant velocity of the last two observations (``fallbacks``).
    """

    def __init__(self, method: str, truth: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        if method == "oracle" and truth is None:
            raise ValueError("the oracle reference needs the leader's true path")
        self.method, self.truth = method, truth
        self.window = None if method == "oracle" else WindowNeighbourPredictor(window_method(method), method)
        self.rate = 10.0 if self.window is None else self.window.rate
        self.fallbacks = 0
        self._key: tuple[float, int] | None = None
        self._kp: tuple[float, np.ndarray, np.ndarray] | None = None

    def keypoints(self, t_hist: np.ndarray, p_hist: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(t_last [s], p_last (3,) [m], key points (4, 3) [m] at t_last + (3, 6, 9, 12) / rate) from the
        observed history t_hist (H,) [s], p_hist (H, 3) [m], H >= 1; cached per last observation."""
        t_hist, p_hist = np.asarray(t_hist, float).reshape(-1), np.asarray(p_hist, float).reshape(-1, 3)
        key = (float(t_hist[-1]), t_hist.size)
        if key == self._key:
            return self._kp
        t_last, p_last = float(t_hist[-1]), p_hist[-1].copy()
        t_kp = t_last + np.asarray(KP_STEPS, float) / self.rate
        if self.truth is not None:
            kp = self.truth(t_kp)[:, :3]
        else:
            out = self.window.frames(t_hist, p_hist)
            if out is None:
                self.fallbacks += 1
                kp = self.window.cv.predict(t_hist, p_hist, t_kp)
            else:
                kp = out[1][np.asarray(KP_STEPS)]
        self._key, self._kp = key, (t_last, p_last, np.asarray(kp, float))
        return self._kp

    def state(self, t_hist: np.ndarray, p_hist: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The leader's predicted (pos [m], vel [m/s]) (K, 6) at ``times`` (K,) [s]."""
        t_last, p_last, kp = self.keypoints(t_hist, p_hist)
        return keypoints_to_state_reference(kp[None], t_last, 1.0 / self.rate, times, p_last[None])[0]

    def trajectory(self, t_hist: np.ndarray, p_hist: np.ndarray) -> Trajectory4D:
        """The predicted leader as a plan: 13 frames from the last observation at the model's rate."""
        t_last = self.keypoints(t_hist, p_hist)[0]
        x = self.state(t_hist, p_hist, t_last + np.arange(13) / self.rate)
        return Trajectory4D.uniform(t_last, 1.0 / self.rate, x[:, :3], x[:, 3:6])
