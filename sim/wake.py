"""``WakeLag``: downwash with its own dynamics -- the static field of :class:`sim.disturbances.Downwash`
reached through a first-order filter, so a UAV passing under another feels a wake that rises and fades.

Configured by ``downwash.tau_rise`` / ``downwash.tau_decay`` [s] (both 0: the static model, no filter). Per UAV
and axis, the force F (M, 3) [N] follows the static target S(p) (M, 3) of all UAVs' positions::

    F' = (S - F) / tau,    tau = tau_rise where |S| > |F| (the wake builds up), else tau_decay

integrated per substep: at the substep's start t_s the world gives the positions (``pre_substep``), S and tau
are taken there and held, and inside the substep ``F(t) = S + (F(t_s) - S) exp(-(t - t_s) / tau)`` exactly (the
world's RK4 stages read it at their times). A step of the target reaches 63 % after tau; 10 % to 90 % takes
2.2 tau. What a moving pass gives (peak, rise time) is measured by ``python -m swarmrt.bench.regime``.
"""

from __future__ import annotations

import numpy as np


class WakeLag:
    """First-order filtered downwash (M, 3) [N]; ``static`` maps positions (M, 3) to the static force (M, 3)."""

    state_dependent = True  # it depends on t inside a substep (the world integrates with RK4)
    substep_varying = True

    def __init__(self, static, n_uav: int, tau_rise: float, tau_decay: float) -> None:
        self.static = static
        self.tau_rise, self.tau_decay = float(tau_rise), float(tau_decay)
        self.value = np.zeros((n_uav, 3))  # F at the current substep's start
        self._target = np.zeros((n_uav, 3))
        self._rate = np.zeros((n_uav, 3))  # 1 / tau per component (inf: instantaneous)
        self._t0 = 0.0
        self._h = 0.0

    def start_tick(self) -> None:
        pass

    def pre_substep(self, t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray) -> None:
        s = self.static(pos)
        tau = np.where(np.abs(s) > np.abs(self.value), self.tau_rise, self.tau_decay)
        self._target, self._t0 = s, float(t)
        with np.errstate(divide="ignore"):
            self._rate = np.where(tau > 0.0, 1.0 / np.where(tau > 0.0, tau, 1.0), np.inf)

    def _at(self, dt: float) -> np.ndarray:
        decay = np.exp(-self._rate * max(dt, 0.0)) if dt > 0.0 else np.where(np.isinf(self._rate), 0.0, 1.0)
        return self._target + (self.value - self._target) * decay

    def advance(self, h: float) -> None:
        self.value = self._at(h)

    def force(self, t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._at(t - self._t0)
