"""``Trajectory4D``: time-stamped 3-D positions, the one trajectory type that crosses module boundaries.

A trajectory is ``T`` samples ``(t_k, p_k)`` with strictly increasing absolute times ``t`` (shape ``(T,)``,
seconds on the swarm clock) and positions ``pos`` (shape ``(T, 3)``, metres, world ENU frame). Optional
velocities ``vel`` (shape ``(T, 3)``, m/s) make the extrapolation use the plan's own end velocity.

:meth:`Trajectory4D.sample` indexes the trajectory by *absolute* time: a plan received late is therefore
shifted by exactly its age. Inside ``[t[0], t[-1]]`` it interpolates linearly; past the end it extrapolates at
constant velocity (the last ``vel`` sample, or the finite difference of the last two samples); before the
start it holds the first sample (a plan from the future only happens with clock skew).

Plans on a uniform grid ``t0 + k dt`` (every plan on the bus) are built with :meth:`Trajectory4D.uniform`,
which skips the checks (the message was validated once, at decode) and samples by index arithmetic instead of
a search: the agent samples every neighbour's plan every tick, and the generic path (three ``np.interp``
calls, the constructor's checks) was a third of the neighbour handling's CPU in a 6-neighbour tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Trajectory4D:
    t: np.ndarray  # (T,) absolute time [s]
    pos: np.ndarray  # (T, 3) [m]
    vel: np.ndarray | None = None  # (T, 3) [m/s] or None
    dt: float | None = None  # grid spacing [s] when t = t[0] + k dt (set by ``uniform``), else None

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
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"Trajectory4D.dt must be > 0, got {self.dt}")

    @classmethod
    def uniform(cls, t0: float, dt: float, pos: np.ndarray, vel: np.ndarray | None = None) -> Trajectory4D:
        """Trusted uniform grid ``t = t0 + k dt``: pos (T, 3) float64, vel (T, 3) or None, dt > 0, all finite,
        as guaranteed by a decoded ``PlanBroadcast``; no checks, no copies."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "t", t0 + dt * np.arange(pos.shape[0]))
        object.__setattr__(obj, "pos", pos)
        object.__setattr__(obj, "vel", vel)
        object.__setattr__(obj, "dt", float(dt))
        return obj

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

    def sample(self, times: np.ndarray, hold_after: float | None = None) -> np.ndarray:
        """Positions (K, 3) at absolute times ``times`` (K,); with ``hold_after`` [s] every time later than it
        is sampled at ``hold_after`` (the trajectory stops moving there)."""
        times = np.asarray(times, dtype=float).reshape(-1)
        if hold_after is not None:
            times = np.minimum(times, hold_after)
        if self.dt is not None:
            return self._sample_uniform(times)
        out = np.empty((times.shape[0], 3))
        for a in range(3):
            out[:, a] = np.interp(times, self.t, self.pos[:, a])
        beyond = times > self.t[-1]
        if np.any(beyond):
            out[beyond] = self.pos[-1] + np.outer(times[beyond] - self.t[-1], self.end_velocity())
        return out

    def _sample_uniform(self, times: np.ndarray) -> np.ndarray:
        """:meth:`sample` on the uniform grid: the same piecewise-linear interpolation, hold before the start and
        constant-velocity extrapolation past the end, by index arithmetic."""
        t0, n = float(self.t[0]), self.pos.shape[0]
        if n == 1:
            out = np.repeat(self.pos, times.shape[0], axis=0)
        else:
            s = np.clip((times - t0) / self.dt, 0.0, n - 1.0)
            i = np.minimum(s.astype(np.intp), n - 2)
            w = (s - i)[:, None]
            out = self.pos[i] * (1.0 - w) + self.pos[i + 1] * w
        beyond = times > self.t[-1]
        if np.any(beyond):
            out[beyond] = self.pos[-1] + np.outer(times[beyond] - self.t[-1], self.end_velocity())
        return out
