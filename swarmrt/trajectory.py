"""``Trajectory4D``: time-stamped 3-D positions, the one trajectory type that crosses module boundaries.

A trajectory is ``T`` samples ``(t_k, p_k)`` with strictly increasing absolute times ``t`` (shape ``(T,)``,
seconds on the swarm clock) and positions ``pos`` (shape ``(T, 3)``, metres, world ENU frame). Optional
velocities ``vel`` (shape ``(T, 3)``, m/s) make the extrapolation use the plan's own end velocity.

:meth:`Trajectory4D.sample` indexes the trajectory by *absolute* time: a plan received late is therefore
shifted by exactly its age. Inside ``[t[0], t[-1]]`` it interpolates linearly; past the end it extrapolates at
constant velocity (the last ``vel`` sample, or the finite difference of the last two samples); before the
start it holds the first sample (a plan from the future only happens with clock skew).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Trajectory4D:
    t: np.ndarray  # (T,) absolute time [s]
    pos: np.ndarray  # (T, 3) [m]
    vel: np.ndarray | None = None  # (T, 3) [m/s] or None

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float).reshape(-1)
        pos = np.asarray(self.pos, dtype=float)
        if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] != t.shape[0] or t.shape[0] < 1:
            raise ValueError(
                f"Trajectory4D needs t (T,) and pos (T, 3) with T >= 1, got {t.shape} and {pos.shape}"
            )
        if t.shape[0] > 1 and not np.all(np.diff(t) > 0):
            raise ValueError("Trajectory4D.t must be strictly increasing")
        vel = None
        if self.vel is not None:
            vel = np.asarray(self.vel, dtype=float)
            if vel.shape != pos.shape:
                raise ValueError(f"Trajectory4D.vel must have shape {pos.shape}, got {vel.shape}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "pos", pos)
        object.__setattr__(self, "vel", vel)

    @classmethod
    def from_grid(cls, t0: float, dt: float, pos: np.ndarray, vel: np.ndarray | None = None) -> Trajectory4D:
        """Uniform grid ``t = t0 + k dt``, k = 0..T-1; pos (T, 3)."""
        pos = np.asarray(pos, dtype=float)
        return cls(t0 + dt * np.arange(pos.shape[0]), pos, vel)

    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    def is_finite(self) -> bool:
        ok = bool(np.all(np.isfinite(self.t)) and np.all(np.isfinite(self.pos)))
        return ok and (self.vel is None or bool(np.all(np.isfinite(self.vel))))

    def end_velocity(self) -> np.ndarray:
        """Velocity (3,) used beyond the end: last ``vel`` sample, else last finite difference, else zero."""
        if self.vel is not None:
            return self.vel[-1].copy()
        if self.t.shape[0] >= 2:
            return (self.pos[-1] - self.pos[-2]) / (self.t[-1] - self.t[-2])
        return np.zeros(3)

    def sample(self, times: np.ndarray) -> np.ndarray:
        """Positions (K, 3) at absolute times ``times`` (K,)."""
        times = np.asarray(times, dtype=float).reshape(-1)
        out = np.empty((times.shape[0], 3))
        for a in range(3):
            out[:, a] = np.interp(times, self.t, self.pos[:, a])
        beyond = times > self.t[-1]
        if np.any(beyond):
            out[beyond] = self.pos[-1] + np.outer(times[beyond] - self.t[-1], self.end_velocity())
        return out
