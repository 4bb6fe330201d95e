"""``Swap``: two UAVs exchange formation slots along the straight line between them (cosine blend)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Swap:
    """UAVs ``i`` and ``j`` exchange slots over ``[t_start, t_start + duration]`` [s]."""

    i: int
    j: int
    t_start: float
    duration: float

    def blend(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s, s', s'' (K,) of the cosine blend."""
        tau = (t - self.t_start) / self.duration
        inside = (tau > 0.0) & (tau < 1.0)
        tau = np.clip(tau, 0.0, 1.0)
        s = 0.5 * (1.0 - np.cos(np.pi * tau))
        ds = np.where(inside, 0.5 * np.pi / self.duration * np.sin(np.pi * tau), 0.0)
        dds = np.where(inside, 0.5 * (np.pi / self.duration) ** 2 * np.cos(np.pi * tau), 0.0)
        return s, ds, dds
