"""Uncertainty-aware separation margin (paper §III-C "uncertainty-aware DNMPC"): the spread of the residual
forecast widens the minimum-separation constraint.

Rule. A force error ``e`` [N] held over the horizon ``N dt`` displaces the UAV by ``e (N dt)^2 / (2 m_bar)``
(double integration of ``e / m_bar``). We take the error as ``kappa`` standard deviations of the forecast's
spread, use the worst tick of the horizon, and cap the result:

    extra = min(cap, kappa * max_k ||std_k||_2 * (N dt)^2 / (2 m_bar))      [m]

``std`` (T, 3) [N] is the per-tick spread over the diffusion samples (zeros for deterministic models, which so
get no extra margin). ``extra`` is added to ``d_min + sep_margin`` for every neighbour on that tick.
"""

from __future__ import annotations

import numpy as np


def uncertainty_margin(
    std: np.ndarray | None, horizon: int, dt: float, mass: float, kappa: float, cap: float
) -> float:
    """Extra separation [m] for a residual spread ``std`` (T, 3) [N] (None or empty: 0)."""
    if std is None or kappa <= 0.0 or cap <= 0.0:
        return 0.0
    std = np.asarray(std, dtype=float)
    if std.size == 0 or not np.all(np.isfinite(std)):
        return 0.0 if std.size == 0 else cap
    worst = float(np.max(np.linalg.norm(std.reshape(-1, 3), axis=1)))
    return float(min(cap, kappa * worst * (horizon * dt) ** 2 / (2.0 * mass)))
