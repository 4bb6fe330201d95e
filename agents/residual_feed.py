"""``ResidualFeed``: what an agent hands its residual model each tick, and the guard around the model.

Per tick t (control index k) the agent calls ``forecast(k, t, p, v, prev)`` with its measured p, v (3,) and the
previous NMPC result, then ``applied(k, u)`` with the force it commands. The condition follows
:mod:`swarmrt.residual.base`:

* ``hist`` (1, H, 15) from the last H ticks k-H .. k-1: measured p, v; ``a_m = (v_{m+1} - v_m) / dt`` (so the
  last row needs this tick's measurement); the commanded u_m; ``Delta_m = u_m + m_bar g - m_bar a_m``;
* ``plan`` (1, T, 6): row 0 the measured (p, v) now, rows j >= 1 the previous plan's state at t + j dt (its
  ``x_plan[j + 1]`` when it was made one tick ago; otherwise row 0 held).

Until H consecutive ticks are known (start-up, or after a gap in k such as a dropped state), the forecast is
None (zero residual). A model exception or a non-finite forecast is counted in ``failures`` and also gives
None: a residual model can never stop the controller. A forecast with any ``|Delta-hat_k| > max_n`` [N]
(``agent.residual_max_n``) is counted in ``rejected`` and flown as zero: a model far outside its training data
(or feeding on its own compensation through u_{t-1}) must not push the UAV away. ``ms`` holds the wall time
of every model call.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from swarmrt.residual.base import N_HIST, ResidualModel
from swarmrt.residual.data import track_features


class ResidualFeed:
    def __init__(
        self,
        model: ResidualModel,
        dt: float,
        mass: float,
        gravity: np.ndarray,
        nmpc_horizon: int,
        max_n: float | None = None,
    ):
        self.model = model
        self.dt, self.mass = float(dt), float(mass)
        self.gravity = np.asarray(gravity, dtype=float).reshape(3)
        self.H = int(model.history)
        self.T = int(min(model.horizon, nmpc_horizon))
        self._states: deque[tuple[int, np.ndarray]] = deque(maxlen=self.H + 1)  # (k, [p, v]) measured
        self._u: dict[int, np.ndarray] = {}
        self.failures = 0
        self.max_n = max_n
        self.rejected = 0  # forecasts above max_n [N], flown as zero
        self.last_error = ""
        self.ms: list[float] = []

    @property
    def active(self) -> bool:
        return self.model.name != "zero"

    def applied(self, k: int, u: np.ndarray) -> None:
        """Record the force commanded at tick k (3,) [N]."""
        self._u[int(k)] = np.asarray(u, dtype=float).reshape(3).copy()
        for old in [m for m in self._u if m < k - self.H]:
            del self._u[old]

    def condition(
        self, k: int, t: float, p: np.ndarray, v: np.ndarray, prev
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """(hist (1, H, 15), plan (1, T_model, 6)) for tick k at time t [s], or None while the history is
        incomplete. ``prev``: the previous ``NmpcResult`` (or None)."""
        x = np.concatenate([np.asarray(p, float).reshape(3), np.asarray(v, float).reshape(3)])
        if self._states and self._states[-1][0] != k - 1:
            self._states.clear()  # a gap: the finite differences would span it
        self._states.append((int(k), x))
        if len(self._states) < self.H + 1 or any(m not in self._u for m in range(k - self.H, k)):
            return None
        xs = np.array([s for _, s in self._states])  # (H+1, 6): ticks k-H .. k
        us = np.array([self._u[m] for m in range(k - self.H, k)] + [np.zeros(3)])  # (H+1, 3), last unused
        # the training windows' own feature function, so run time and training agree by construction
        hist = (
            track_features(xs[:, :3], xs[:, 3:], us, None, self.dt, self.mass, self.gravity)[None]
            if self.H
            else np.zeros((1, 0, N_HIST))
        )
        assert hist.shape == (1, self.H, N_HIST)
        plan = np.repeat(x[None, None], self.model.horizon, axis=1)
        if prev is not None and abs(prev.t0 - (t - self.dt)) < 1e-6 and prev.x_plan.shape[0] > 2:
            n = min(self.model.horizon - 1, prev.x_plan.shape[0] - 2)
            plan[0, 1 : 1 + n] = prev.x_plan[2 : 2 + n]
            plan[0, 1 + n :] = plan[0, n]
        return hist, plan

    def forecast(
        self, k: int, t: float, p: np.ndarray, v: np.ndarray, prev
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(delta (T, 3), std (T, 3)) [N] for the NMPC, or (None, None) for zero."""
        if not self.active:
            return None, None
        tic = None
        try:
            cond = self.condition(k, t, p, v, prev)
            if cond is None:
                return None, None
            tic = time.perf_counter()
            mean, std = self.model.forecast(*cond)
            mean, std = np.asarray(mean)[0, : self.T], np.asarray(std)[0, : self.T]
            if mean.shape != (self.T, 3) or not (np.isfinite(mean).all() and np.isfinite(std).all()):
                raise ValueError(f"forecast has shape {mean.shape} or is not finite")
            if self.max_n is not None and float(np.max(np.linalg.norm(mean, axis=1))) > self.max_n:
                self.rejected += 1  # implausible: a model outside its data must not push the UAV away
                return None, None
        except Exception as exc:  # noqa: BLE001 - any failure (condition or model) falls back to nominal
            self.failures += 1
            self.last_error = f"{type(exc).__name__}: {exc}"[:200]
            return None, None
        finally:
            if tic is not None:
                self.ms.append(1e3 * (time.perf_counter() - tic))
        return mean, std
