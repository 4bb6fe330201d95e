"""Named formation layouts and reference trajectories.

World frame ENU (z up), SI units, times in seconds on the swarm clock. A formation reference is a centre
trajectory plus one constant offset per UAV (world frame, not rotated with heading)::

    p_ref_i(t) = c(t) + o_i(t),    o_i constant except during a slot swap

* layouts: :func:`triangle_offsets`, :func:`polygon_offsets`, :func:`grid_offsets`, :func:`formation_offsets`
  return (M, 3) offsets in the horizontal plane with centroid at the origin;
* centre trajectories (:class:`Hover`, :class:`Circle`, :class:`Line`, :class:`Lemniscate`) map times (K,) to
  position, velocity, acceleration, each (K, 3), analytically;
* :class:`FormationReference` gives ``ref(i, t) -> (K, 6)`` (pos, vel) and ``acc(i, t) -> (K, 3)``; its
  :class:`Swap` option exchanges two slots along the straight line between them with the cosine blend
  ``s(tau) = (1 - cos(pi tau)) / 2``, ``tau = (t - t_start) / duration`` clipped to [0, 1], so the two UAVs
  would meet halfway without a separation constraint; velocity is continuous, acceleration bounded;
* :data:`SCENARIOS` maps a name to a factory returning a :class:`Scenario` (reference + matching x0).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

PVA = tuple[np.ndarray, np.ndarray, np.ndarray]  # position, velocity, acceleration, each (K, 3)


# ---------------------------------------------------------------- layouts


def polygon_offsets(m: int, d_ref: float) -> np.ndarray:
    """Regular m-gon (M, 3) with side ``d_ref`` [m], centroid at origin, first vertex on +y; m=2 is a pair on x."""
    if m < 1 or d_ref <= 0:
        raise ValueError(f"polygon_offsets needs m >= 1 and d_ref > 0, got {m}, {d_ref}")
    if m == 1:
        return np.zeros((1, 3))
    if m == 2:
        return np.array([[-0.5 * d_ref, 0.0, 0.0], [0.5 * d_ref, 0.0, 0.0]])
    radius = d_ref / (2.0 * np.sin(np.pi / m))
    ang = np.pi / 2 + 2.0 * np.pi * np.arange(m) / m
    return np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(m)], axis=1)


def triangle_offsets(d_ref: float) -> np.ndarray:
    """Equilateral triangle (3, 3) with side ``d_ref`` [m] in the horizontal plane, centroid at origin."""
    return polygon_offsets(3, d_ref)


def grid_offsets(m: int, spacing: float, cols: int | None = None) -> np.ndarray:
    """M UAVs on a horizontal grid (M, 3), row-major, ``cols`` = ceil(sqrt(M)) by default, centroid at origin."""
    if m < 1 or spacing <= 0:
        raise ValueError(f"grid_offsets needs m >= 1 and spacing > 0, got {m}, {spacing}")
    cols = cols or int(np.ceil(np.sqrt(m)))
    idx = np.arange(m)
    xy = np.stack([idx % cols, idx // cols], axis=1).astype(float) * spacing
    out = np.concatenate([xy, np.zeros((m, 1))], axis=1)
    return out - out.mean(axis=0)


def formation_offsets(m: int, d_ref: float) -> np.ndarray:
    """Default layout: regular polygon of side ``d_ref`` for M <= 6, grid with spacing ``d_ref`` beyond."""
    return polygon_offsets(m, d_ref) if m <= 6 else grid_offsets(m, d_ref)


# ---------------------------------------------------------------- centre trajectories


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


# ---------------------------------------------------------------- formation reference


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


@dataclass(frozen=True, eq=False)
class FormationReference:
    """Per-UAV references from ``centre`` plus ``offsets`` (M, 3); ``swap``: Swap(s) or (i, j, t_start, dur)."""

    centre: CentreTrajectory
    offsets: np.ndarray
    swap: Swap | tuple | Sequence[Swap | tuple] | None = None
    swaps: tuple[Swap, ...] = field(init=False)

    def __post_init__(self) -> None:
        off = np.array(self.offsets, dtype=float)
        if off.ndim != 2 or off.shape[1] != 3:
            raise ValueError(f"FormationReference.offsets must be (M, 3), got {off.shape}")
        raw = [] if self.swap is None else self.swap
        single = isinstance(raw, Swap) or (isinstance(raw, tuple) and raw and np.isscalar(raw[0]))
        swaps = tuple(s if isinstance(s, Swap) else Swap(*s) for s in ([raw] if single else raw))
        for s in swaps:
            if not (0 <= s.i < off.shape[0] and 0 <= s.j < off.shape[0] and s.i != s.j and s.duration > 0):
                raise ValueError(f"invalid swap {s} for {off.shape[0]} UAVs")
        object.__setattr__(self, "offsets", off)
        object.__setattr__(self, "swaps", tuple(sorted(swaps, key=lambda s: s.t_start)))

    @property
    def n_uav(self) -> int:
        return self.offsets.shape[0]

    def slot_offsets(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offsets and their first two derivatives, each (K, M, 3), swaps applied in start order."""
        t = _t(t)
        o = np.broadcast_to(self.offsets, (t.size, *self.offsets.shape)).copy()
        do, ddo = np.zeros_like(o), np.zeros_like(o)
        for sw in self.swaps:
            s, ds, dds = (x[:, None] for x in sw.blend(t))
            # new_i = o_i + s (o_j - o_i), new_j = o_j - s (o_j - o_i), differentiated twice
            d0, d1, d2 = (a[:, sw.j] - a[:, sw.i] for a in (o, do, ddo))
            for a, step in ((o, s * d0), (do, s * d1 + ds * d0), (ddo, s * d2 + 2 * ds * d1 + dds * d0)):
                a[:, sw.i] += step
                a[:, sw.j] -= step
        return o, do, ddo

    def ref_all(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations of every UAV's reference, each (K, M, 3)."""
        cp, cv, ca = self.centre(_t(t))
        o, do, ddo = self.slot_offsets(t)
        return cp[:, None] + o, cv[:, None] + do, ca[:, None] + ddo

    def ref(self, i: int, t: np.ndarray) -> np.ndarray:
        """UAV ``i`` reference (K, 6) = (pos [m], vel [m/s]) at times ``t`` (K,)."""
        p, v, _ = self.ref_all(t)
        return np.concatenate([p[:, i], v[:, i]], axis=1)

    def acc(self, i: int, t: np.ndarray) -> np.ndarray:
        """UAV ``i`` reference acceleration (K, 3) [m/s^2]."""
        return self.ref_all(t)[2][:, i]

    def x0(self, t0: float = 0.0) -> np.ndarray:
        """States (M, 6) on the reference at ``t0`` (a consistent initial condition)."""
        p, v, _ = self.ref_all(np.array([t0]))
        return np.concatenate([p[0], v[0]], axis=1)

    def d_ref(self, t: float | None = None) -> np.ndarray:
        """Pairwise reference distances (M, M) [m] at ``t`` (None: base offsets, the formation's d_ref_ij)."""
        o = self.offsets if t is None else self.slot_offsets(np.array([t]))[0][0]
        return np.linalg.norm(o[:, None] - o[None, :], axis=-1)


# ---------------------------------------------------------------- registry


@dataclass(frozen=True, eq=False)
class Scenario:
    name: str
    reference: FormationReference
    duration: float  # [s]
    d_ref: float  # [m] nominal neighbour spacing

    @property
    def n_uav(self) -> int:
        return self.reference.n_uav

    def x0(self) -> np.ndarray:
        """Initial states (M, 6) on the reference at t=0."""
        return self.reference.x0(0.0)


def _tri(
    name: str, centre: CentreTrajectory, d_ref: float, duration: float, swap: Swap | None = None
) -> Scenario:
    return Scenario(name, FormationReference(centre, triangle_offsets(d_ref), swap=swap), duration, d_ref)


def _grid(name: str, centre: CentreTrajectory, n_uav: int, d_ref: float, duration: float) -> Scenario:
    return Scenario(name, FormationReference(centre, grid_offsets(n_uav, d_ref)), duration, d_ref)


def _triangle_hover(d_ref: float = 1.2, altitude: float = 2.0, duration: float = 20.0) -> Scenario:
    return _tri("triangle-hover", Hover((0.0, 0.0, altitude)), d_ref, duration)


def _triangle_circle(d_ref: float = 1.2, speed: float = 8.0, radius: float = 20.0, altitude: float = 2.0,
                     duration: float = 30.0) -> Scenario:  # fmt: skip
    return _tri("triangle-circle", Circle(radius, speed, altitude), d_ref, duration)


def _triangle_line(d_ref: float = 1.2, speed: float = 8.0, altitude: float = 2.0,
                   duration: float = 20.0) -> Scenario:  # fmt: skip
    return _tri("triangle-line", Line((speed, 0.0, 0.0), (0.0, 0.0, altitude)), d_ref, duration)


def _triangle_lemniscate(d_ref: float = 1.2, a: float = 10.0, period: float = 20.0, altitude: float = 2.0,
                         duration: float = 40.0) -> Scenario:  # fmt: skip
    return _tri("triangle-lemniscate", Lemniscate(a, period, altitude), d_ref, duration)


def _triangle_swap(d_ref: float = 1.2, altitude: float = 2.0, i: int = 0, j: int = 1, t_start: float = 2.0,
                   swap_duration: float = 4.0, duration: float = 10.0) -> Scenario:  # fmt: skip
    swap = Swap(i, j, t_start, swap_duration)
    return _tri("triangle-swap", Hover((0.0, 0.0, altitude)), d_ref, duration, swap)


def _grid_hover(n_uav: int = 10, d_ref: float = 1.2, altitude: float = 2.0,
                duration: float = 20.0) -> Scenario:  # fmt: skip
    return _grid("grid-hover", Hover((0.0, 0.0, altitude)), n_uav, d_ref, duration)


def _grid_circle(n_uav: int = 30, d_ref: float = 1.2, speed: float = 8.0, radius: float = 30.0,
                 altitude: float = 2.0, duration: float = 30.0) -> Scenario:  # fmt: skip
    return _grid("grid-circle", Circle(radius, speed, altitude), n_uav, d_ref, duration)


SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "triangle-hover": _triangle_hover,
    "triangle-circle": _triangle_circle,
    "triangle-line": _triangle_line,
    "triangle-lemniscate": _triangle_lemniscate,
    "triangle-swap": _triangle_swap,
    "grid-hover": _grid_hover,
    "grid-circle": _grid_circle,
}


def make_scenario(name: str, **kwargs: float) -> Scenario:
    """Build scenario ``name`` with factory keyword overrides (unknown keywords raise TypeError naming them)."""
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join(sorted(SCENARIOS))}")
    return SCENARIOS[name](**kwargs)
