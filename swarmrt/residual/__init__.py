"""Residual-dynamics models Delta-hat for the NMPC. ``make_residual(name)``; learned ones import torch lazily.

Interface: ``predict(history) -> (T, 3) | None`` residual force [N] over the horizon, None meaning zero.
"""

from __future__ import annotations

import numpy as np


class ZeroResidual:
    """The nominal DNMPC: Delta-hat = 0."""

    name = "zero"

    def predict(self, history: dict[str, np.ndarray] | None = None) -> np.ndarray | None:
        return None


def make_residual(name: str):
    if name == "zero":
        return ZeroResidual()
    raise ValueError(f"agent.residual: unknown residual model {name!r} (available: zero)")
