"""``ActuatorLag``: the applied force follows the commanded one through a first-order lag, per world axis.

Configured by :class:`swarmrt.config.disturbances.ActuatorConfig` (``sim.disturbances.actuator``). With the
command u_c (M, 3) [N] held over a tick (the sim's zero-order hold) the lag ``u_a' = (u_c - u_a) / tau`` has the
exact solution ``u_a(t) = u_c + (u_a(t_k) - u_c) exp(-(t - t_k) / tau)`` inside the tick, which the world
evaluates at every RK4 stage of every substep (so the lag is integrated at the substep rate without a
discretisation error of its own). A step of the command reaches 1 - 1/e = 63.2 % of its size after tau.
Every applied force is a convex combination of two commands inside the vehicle limits, so it is inside them
too (the limit set of :mod:`sim.limits` is convex). The residual keeps the commanded force
(``Delta = u_c + m_bar g - m_bar a``), so it contains ``u_c - u_a``: the lag is part of Delta.
"""

from __future__ import annotations

import numpy as np

from swarmrt.config.disturbances import ActuatorConfig


class ActuatorLag:
    """M actuators; ``state`` (M, 3) [N] is the applied force at the start of the current tick."""

    def __init__(self, cfg: ActuatorConfig, u0: np.ndarray) -> None:
        self.tau = np.asarray(cfg.tau, dtype=float)  # (3,) [s]
        self.state = np.array(u0, dtype=float)
        self._cmd = self.state.copy()
        self._t0 = 0.0

    def begin(self, u_cmd: np.ndarray, t0: float) -> None:
        """A tick starts at ``t0`` [s] with the command ``u_cmd`` (M, 3) [N] held over it."""
        self._cmd = np.asarray(u_cmd, dtype=float)
        self._t0 = float(t0)

    def applied(self, t: float) -> np.ndarray:
        """Applied force (M, 3) [N] at time ``t`` [s] of the current tick."""
        return self._cmd + (self.state - self._cmd) * np.exp(-(t - self._t0) / self.tau)

    def end(self, t1: float) -> None:
        """The tick ends at ``t1`` [s]: the applied force then is the next tick's start."""
        self.state = self.applied(t1)
