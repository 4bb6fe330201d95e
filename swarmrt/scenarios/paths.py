"""Centre trajectories: times (K,) [s] -> position, velocity, acceleration, each (K, 3), analytically
(ENU, SI). :class:`Hover`, :class:`Line`, :class:`Circle`, :class:`Lemniscate`; :class:`~swarmrt.scenarios.wander.Wander`
is the seeded random one."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

PVA = tuple[np.ndarray, np.ndarray, np.ndarray]  # position, velocity, acceleration, each (K, 3)


class CentreTrajectory(Protocol):
    def __call__(self, t: np.ndarray) -> PVA: ...


def _t(t: np.ndarray | float) -> np.ndarray:
    return np.atleast_1d(np.asarray(t, dtype=float)).reshape(-1)


@dataclass(frozen=True)
class Hover:
    """Fixed centre ``center`` (3,) [m]."""

    center: tuple[float, float, float] = (0.0, 0.0, 2.0)

    def __call__(self, t: np.ndarray) -> PVA:
        t = _t(t)
        z = np.zeros((t.size, 3))
        return np.tile(np.asarray(self.center, dtype=float), (t.size, 1)), z, z.copy()


@dataclass(frozen=True)
class Line:
    """Constant velocity ``velocity`` (3,) [m/s] from ``start`` (3,) [m] at t=0."""

    velocity: tuple[float, float, float] = (8.0, 0.0, 0.0)
    start: tuple[float, float, float] = (0.0, 0.0, 2.0)

    def __call__(self, t: np.ndarray) -> PVA:
        t = _t(t)
        v = np.asarray(self.velocity, dtype=float)
        pos = np.asarray(self.start, dtype=float) + t[:, None] * v
        return pos, np.tile(v, (t.size, 1)), np.zeros((t.size, 3))


@dataclass(frozen=True)
class Circle:
    """Horizontal circle of ``radius`` [m] at ``speed`` [m/s] (counter-clockwise), height ``altitude`` [m]."""

    radius: float = 20.0
    speed: float = 8.0
    altitude: float = 2.0
    center_xy: tuple[float, float] = (0.0, 0.0)
    phase: float = 0.0  # [rad] angle at t=0

    def __call__(self, t: np.ndarray) -> PVA:
        t = _t(t)
        w = self.speed / self.radius
        th = w * t + self.phase
        c, s, z = np.cos(th), np.sin(th), np.zeros(t.size)
        pos = np.stack([self.radius * c, self.radius * s, np.full(t.size, self.altitude)], axis=1)
        pos[:, :2] += np.asarray(self.center_xy, dtype=float)
        vel = self.radius * w * np.stack([-s, c, z], axis=1)
        acc = -self.radius * w * w * np.stack([c, s, z], axis=1)
        return pos, vel, acc


@dataclass(frozen=True)
class Lemniscate:
    """Figure eight of Gerono: x = a sin(w t), y = (a/2) sin(2 w t), w = 2 pi / period; z = altitude."""

    a: float = 10.0
    period: float = 20.0
    altitude: float = 2.0

    def __call__(self, t: np.ndarray) -> PVA:
        t = _t(t)
        w = 2.0 * np.pi / self.period
        z = np.zeros(t.size)
        pos = np.stack(
            [self.a * np.sin(w * t), 0.5 * self.a * np.sin(2 * w * t), np.full(t.size, self.altitude)], 1
        )
        vel = np.stack([self.a * w * np.cos(w * t), self.a * w * np.cos(2 * w * t), z], 1)
        acc = np.stack([-self.a * w * w * np.sin(w * t), -2 * self.a * w * w * np.sin(2 * w * t), z], 1)
        return pos, vel, acc
