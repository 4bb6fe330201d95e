"""The residual-model contract (paper §III-B): every Delta-hat model, zero or learned, behind one array API.

Paper: ``m_bar p'' = u - Delta(p, p', p'')``; a model samples ``Delta_{1:T}`` given ``Omega_{1:T} = (p, p', p'')``
and ``u_{1:T}``, with ``u_{t-1}`` as the proxy for the not-yet-solved input under receding horizon.

What conditions a forecast at tick t of one UAV (all SI, world frame ENU, z up; rows are control ticks, dt apart):

* ``hist`` (B, H, 15): the last H *observed* ticks t-H .. t-1, features ``HIST_FEATURES`` =
  p (3) [m], v (3) [m/s], a (3) [m/s^2] with ``a_k = (v_{k+1} - v_k) / dt`` (so row t-1 uses the state measured
  at t), u (3) [N] the force applied at that tick, and the observed residual
  ``Delta_k = u_k + m_bar g - m_bar a_k`` (3) [N]. This is exactly a slice of the dataset's control log.
* ``plan`` (B, T, 6): the *planned* ticks t .. t+T-1, features ``PLAN_FEATURES`` = p, v. At run time this is
  the previous NMPC solution shifted by one tick (its states 1..T, the last held), with row 0 replaced by the
  measured state p_t, v_t; in training it is the logged future. The latest known input ``u_{t-1}`` (last
  row of ``hist``) is the receding-horizon proxy for the inputs not yet solved.
  Planned accelerations and forces are deliberately *not* part of the condition, and sequence models
  (diffusion, gpt) use only row 0 of ``plan``: in training the logged future (a, u) -- or the future v
  sequence together with u_{t-1} -- give Delta = u + m_bar g - m_bar a almost exactly, while at run time the
  plan was made with the previous Delta-hat, so a model that used them would learn to echo its own last
  estimate. Per-state regressors (gp, dnn) evaluate each planned (p, v) row on its own.
* output ``mean`` (B, T, 3) [N]: Delta-hat for ticks t .. t+T-1; ``std`` (B, T, 3) [N]: the spread over
  samples (zeros for deterministic models). The NMPC holds the last value beyond T (T <= N).

Models may ignore parts of the condition (the GP uses only the planned velocity, say), and must treat absolute
x, y as meaningless (re-centre positions on the last observed one). Learned models import torch lazily.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

HIST_FEATURES = ("px", "py", "pz", "vx", "vy", "vz", "ax", "ay", "az", "ux", "uy", "uz", "dx", "dy", "dz")
PLAN_FEATURES = HIST_FEATURES[:6]
N_HIST, N_PLAN = len(HIST_FEATURES), len(PLAN_FEATURES)


class ResidualModel(Protocol):
    """What the agent, the evaluations and ``swarmrt bench residual`` call."""

    name: str
    history: int  # H, observed ticks needed (0: none)
    horizon: int  # T, forecast ticks

    def forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """hist (B, H, 15), plan (B, T, 6) -> (mean (B, T, 3), std (B, T, 3)) [N]. Raises ValueError on bad
        shapes or non-finite input."""
        ...


def check_condition(
    hist: np.ndarray, plan: np.ndarray, history: int, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """Validate and return float64 copies of hist (B, H, 15) and plan (B, T, 6); clear ValueError otherwise."""
    hist, plan = np.asarray(hist, dtype=np.float64), np.asarray(plan, dtype=np.float64)
    if hist.ndim != 3 or hist.shape[1:] != (history, N_HIST):
        raise ValueError(f"hist must have shape (B, {history}, {N_HIST}) ({HIST_FEATURES}), got {hist.shape}")
    if plan.ndim != 3 or plan.shape[1:] != (horizon, N_PLAN):
        raise ValueError(f"plan must have shape (B, {horizon}, {N_PLAN}) ({PLAN_FEATURES}), got {plan.shape}")
    if hist.shape[0] != plan.shape[0]:
        raise ValueError(f"hist and plan batch sizes differ: {hist.shape[0]} vs {plan.shape[0]}")
    for name, arr in (("hist", hist), ("plan", plan)):
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} contains NaN/inf")
    return hist, plan


class ZeroResidual:
    """The nominal DNMPC: Delta-hat = 0 (needs no history)."""

    name = "zero"

    def __init__(self, horizon: int = 1) -> None:
        self.history, self.horizon = 0, horizon

    def forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b = np.asarray(plan).shape[0]
        z = np.zeros((b, self.horizon, 3))
        return z, z.copy()


class HoldLastResidual:
    """Reference, not a paper method: the last observed residual Delta_{t-1} held over the horizon (a
    one-step disturbance observer). Any learned model should beat it to be worth its cost."""

    name = "hold"

    def __init__(self, horizon: int = 8) -> None:
        self.history, self.horizon = 1, horizon

    def forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hist, plan = check_condition(hist, plan, self.history, self.horizon)
        mean = np.repeat(hist[:, -1:, 12:15], self.horizon, axis=1)
        return mean, np.zeros_like(mean)
