"""Named formation layouts and reference trajectories.

World frame ENU (z up), SI units, times in seconds on the swarm clock. A formation reference is a centre
trajectory plus one constant offset per UAV (world frame, not rotated with heading)::

    p_ref_i(t) = c(t) + o_i(t),    o_i constant except during a slot swap

* layouts: :func:`triangle_offsets`, :func:`polygon_offsets`, :func:`grid_offsets`, :func:`formation_offsets`
  return (M, 3) offsets in the horizontal plane with centroid at the origin;
* centre trajectories (:class:`Hover`, :class:`Circle`, :class:`Line`, :class:`Lemniscate`) map times (K,) to
  position, velocity, acceleration, each (K, 3), analytically; :class:`Wander` is a seeded smooth random path
  (speed phases accelerate / decelerate / steady, smoothly varying curvature, gentle climbs) whose time-mean
  speed and time-mean curvature equal its parameters exactly over ``[0, duration]``;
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


def _time_mean(f: np.ndarray, t: np.ndarray) -> float:
    """Trapezoidal time mean of samples ``f`` (K,) at times ``t`` (K,)."""
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)) / (t[-1] - t[0]))


def _blend_sum(t: np.ndarray, base: float, t0: np.ndarray, dur: np.ndarray, jump: np.ndarray) -> PVA:
    """f(t) = base + sum_i jump_i s((t - t0_i) / dur_i), s(tau) = (1 - cos(pi tau)) / 2 on [0, 1]; f, f', f''.

    ``t`` (K,) must be sorted (it is the generation grid).
    """
    f, df, ddf = np.full(t.size, float(base)), np.zeros(t.size), np.zeros(t.size)
    for a, d, j in zip(t0, dur, jump, strict=True):
        lo, hi = np.searchsorted(t, a, "right"), np.searchsorted(t, a + d, "left")
        f[hi:] += j
        tau, w = (t[lo:hi] - a) / d, np.pi / d
        f[lo:hi] += j * 0.5 * (1.0 - np.cos(np.pi * tau))
        df[lo:hi] += j * 0.5 * w * np.sin(np.pi * tau)
        ddf[lo:hi] += j * 0.5 * w * w * np.cos(np.pi * tau)
    return f, df, ddf


@dataclass(frozen=True, eq=False)
class Wander:
    """Seeded smooth random centre path: speed phases, varying curvature, gentle climbs. ENU, SI.

    Horizontal speed ``v(t)`` holds a level, then moves to a new level with a cosine blend (accelerate /
    decelerate phases, mean rate ``accel`` up and ``accel * accel_frac / decel_frac`` down, so the time shares
    of up, down and steady phases are ``accel_frac``, ``decel_frac`` and the rest). Levels ~ N(speed_mean,
    speed_std) clipped to ``[max(min_speed, mean - 2.5 std), mean + 2.5 std]``, consecutive levels at least
    ``dv_min`` apart. The signed curvature ``kappa(t)`` [1/m] likewise holds levels (|kappa| ~ gamma with mean
    ``curvature_mean`` and std ``curvature_std``, random sign) for ~``turn_hold`` s with ~``turn_blend`` s cosine
    blends; heading rate ``psi' = v kappa``. Height: ``altitude`` plus levels ~ N(0, climb) (clipped to keep
    ``z >= min_altitude``) with 3-5 s blends. After generation the speed levels are shifted and the curvature
    scaled so that the time means over ``[0, duration]`` of the 3D speed ``||v||`` and of the 3D path curvature
    ``||v x a|| / ||v||^3`` equal ``speed_mean`` and ``curvature_mean`` (to ~1e-4; climbs add a little).

    Velocity and acceleration are sampled on a grid of ``grid_dt`` over ``[0, duration + margin]``; the velocity
    is the C^1 cubic Hermite spline through them, position its exact integral, acceleration its exact
    derivative (so pos/vel/acc are mutually consistent). Outside the grid: constant velocity.
    """

    seed: int = 0
    duration: float = 60.0  # [s] span over which the means are exact
    speed_mean: float = 3.0  # [m/s]
    speed_std: float = 0.6  # [m/s] spread of the speed levels
    accel: float = 0.8  # [m/s^2] mean tangential acceleration of an accelerate phase
    accel_frac: float = 0.25  # time share of accelerate phases
    decel_frac: float = 0.3  # time share of decelerate phases
    dv_min: float = 0.5  # [m/s] minimum speed change of a phase
    min_speed: float = 1.0  # [m/s]
    curvature_mean: float = 0.1  # [1/m] time mean of |kappa|
    curvature_std: float = 0.06  # [1/m] spread of the |kappa| levels
    turn_hold: float = 4.0  # [s] mean hold of a curvature level
    turn_blend: float = 1.5  # [s] mean blend between curvature levels
    altitude: float = 3.0  # [m] base height of the centre
    climb: float = 0.3  # [m] std of the height levels (0: level flight)
    min_altitude: float = 1.0  # [m]
    start_xy: tuple[float, float] = (0.0, 0.0)
    margin: float = 20.0  # [s] grid beyond duration (NMPC horizon, predictors)
    grid_dt: float = 0.02  # [s]

    def __post_init__(self) -> None:
        if not (self.duration > 0 and self.speed_mean > self.min_speed > 0 and self.accel > 0):
            raise ValueError(
                f"Wander needs duration > 0, speed_mean > min_speed > 0, accel > 0; got {self.duration}, "
                f"{self.speed_mean}, {self.min_speed}, {self.accel}"
            )
        if not (0 < self.accel_frac and 0 < self.decel_frac and self.accel_frac + self.decel_frac < 1):
            raise ValueError("Wander needs accel_frac > 0, decel_frac > 0, accel_frac + decel_frac < 1")
        if self.curvature_mean < 0 or self.curvature_std < 0 or self.speed_std < 0 or self.climb < 0:
            raise ValueError("Wander: curvature_mean, curvature_std, speed_std, climb must be >= 0")
        rng = np.random.default_rng(int(self.seed))
        r_speed, r_turn, r_climb, r_head = rng.spawn(4)
        t_end = self.duration + self.margin
        n = int(np.ceil(t_end / self.grid_dt)) + 1
        tg = np.arange(n) * self.grid_dt
        z, dz, ddz = self._height(r_climb, tg, t_end)
        v, dv, _ = self._speed(r_speed, tg, t_end, dz)
        kap = self._curvature(r_turn, tg, t_end)
        psi0 = float(r_head.uniform(-np.pi, np.pi))
        w = tg <= self.duration
        for _ in range(4):  # scale kappa so that the 3D curvature ||v x a|| / ||v||^3 has the time mean
            omega = v * kap  # heading rate [rad/s]
            psi = psi0 + np.concatenate([[0.0], np.cumsum(0.5 * (omega[1:] + omega[:-1]) * self.grid_dt)])
            c, s = np.cos(psi), np.sin(psi)
            vel = np.stack([v * c, v * s, dz], axis=1)
            acc = np.stack([dv * c - v * omega * s, dv * s + v * omega * c, ddz], axis=1)
            k3 = np.linalg.norm(np.cross(vel, acc), axis=1) / np.linalg.norm(vel, axis=1) ** 3
            mean3 = _time_mean(k3[w], tg[w]) if w.sum() > 1 else 0.0
            if self.curvature_mean == 0.0 or mean3 == 0.0 or abs(mean3 / self.curvature_mean - 1) < 1e-6:
                break
            kap = kap * (self.curvature_mean / mean3)
        h = self.grid_dt
        # exact integral of the Hermite spline over each interval -> positions at the nodes
        seg = h * (0.5 * (vel[:-1] + vel[1:]) + h * (acc[:-1] - acc[1:]) / 12.0)
        pos0 = np.array([self.start_xy[0], self.start_xy[1], z[0]])
        pos = pos0 + np.concatenate([np.zeros((1, 3)), np.cumsum(seg, axis=0)])
        for name, val in (("_tg", tg), ("_pos", pos), ("_vel", vel), ("_acc", acc)):
            object.__setattr__(self, name, val)

    # ---------------------------------------------------------------- profile generation
    def _speed(self, rng: np.random.Generator, tg: np.ndarray, t_end: float, vz: np.ndarray) -> PVA:
        m, sd = self.speed_mean, self.speed_std
        lo, hi = max(self.min_speed, m - 2.5 * sd), m + 2.5 * sd
        dv_min = min(self.dv_min, 0.5 * (hi - lo))
        a_up = self.accel
        a_dn = self.accel * self.accel_frac / self.decel_frac
        ratio = (1.0 - self.accel_frac - self.decel_frac) / (self.accel_frac + self.decel_frac)
        level = float(np.clip(rng.normal(m, sd), lo, hi))
        base, t0, dur, jump = level, [], [], []
        t, d_prev = 0.0, dv_min / a_up
        while t < t_end:
            t += ratio * d_prev * rng.uniform(0.5, 1.5)
            for _ in range(100):
                new = float(np.clip(rng.normal(m, sd), lo, hi))
                if abs(new - level) >= dv_min:
                    break
            else:
                new = lo if level - lo > hi - level else hi
            d = abs(new - level) / (a_up if new > level else a_dn)
            t0.append(t), dur.append(d), jump.append(new - level)
            t, d_prev, level = t + d, d, new
        t0a, dura, jumpa = np.array(t0), np.array(dur), np.array(jump)
        v, _, _ = _blend_sum(tg, base, t0a, dura, jumpa)
        w = tg <= self.duration
        shift = 0.0
        for _ in range(3 if w.sum() > 1 else 0):  # 3D speed mean == m (vertical part is small)
            shift += m - _time_mean(np.hypot(v[w] + shift, vz[w]), tg[w])
        v, dv, ddv = _blend_sum(tg, base + shift, t0a, dura, jumpa)
        return np.maximum(v, 0.2), dv, ddv

    def _curvature(self, rng: np.random.Generator, tg: np.ndarray, t_end: float) -> np.ndarray:
        m, sd = self.curvature_mean, self.curvature_std
        if m == 0.0:
            return np.zeros(tg.size)

        def draw() -> float:
            mag = rng.gamma((m / sd) ** 2, sd * sd / m) if sd > 0 else m
            return float(mag if rng.random() < 0.5 else -mag)

        level = draw()
        base, t0, dur, jump = level, [], [], []
        t = self.turn_hold * rng.uniform(0.0, 1.0)
        while t < t_end:
            new = draw()
            d = self.turn_blend * rng.uniform(0.6, 1.4)
            t0.append(t), dur.append(d), jump.append(new - level)
            t, level = t + d + self.turn_hold * rng.uniform(0.4, 1.6), new
        kap, _, _ = _blend_sum(tg, base, np.array(t0), np.array(dur), np.array(jump))
        w = tg <= self.duration
        mean_abs = _time_mean(np.abs(kap[w]), tg[w]) if w.sum() > 1 else m
        return kap * (m / mean_abs) if mean_abs > 0 else kap

    def _height(self, rng: np.random.Generator, tg: np.ndarray, t_end: float) -> PVA:
        if self.climb == 0.0:
            z = np.zeros(tg.size)
            return z + self.altitude, z, z.copy()
        lo = self.min_altitude - self.altitude
        level = 0.0
        t0, dur, jump = [], [], []
        t = rng.uniform(2.0, 6.0)
        while t < t_end:
            new = float(np.clip(rng.normal(0.0, self.climb), max(lo, -2.5 * self.climb), 2.5 * self.climb))
            d = rng.uniform(3.0, 5.0)
            t0.append(t), dur.append(d), jump.append(new - level)
            t, level = t + d + rng.uniform(2.0, 6.0), new
        return _blend_sum(tg, self.altitude, np.array(t0), np.array(dur), np.array(jump))

    # ---------------------------------------------------------------- evaluation
    def __call__(self, t: np.ndarray) -> PVA:
        t = _t(t)
        tg, h = self._tg, self.grid_dt
        k = np.clip(np.floor(t / h).astype(int), 0, tg.size - 2)
        tau = np.clip((t - tg[k]) / h, 0.0, 1.0)[:, None]
        v0, v1, a0, a1 = self._vel[k], self._vel[k + 1], self._acc[k], self._acc[k + 1]
        t2, t3, t4 = tau**2, tau**3, tau**4
        vel = (2 * t3 - 3 * t2 + 1) * v0 + (t3 - 2 * t2 + tau) * h * a0 + (3 * t2 - 2 * t3) * v1
        vel = vel + (t3 - t2) * h * a1
        acc = ((6 * t2 - 6 * tau) * v0 + (6 * tau - 6 * t2) * v1) / h
        acc = acc + (3 * t2 - 4 * tau + 1) * a0 + (3 * t2 - 2 * tau) * a1
        pos = self._pos[k] + h * (
            (0.5 * t4 - t3 + tau) * v0 + (0.25 * t4 - 2.0 * t3 / 3.0 + 0.5 * t2) * h * a0
            + (t3 - 0.5 * t4) * v1 + (0.25 * t4 - t3 / 3.0) * h * a1
        )  # fmt: skip
        # outside the grid: constant velocity from the end node
        for outside, node in ((t < tg[0], 0), (t > tg[-1], -1)):
            if np.any(outside):
                dt_out = (t[outside] - tg[node])[:, None]
                pos[outside] = self._pos[node] + dt_out * self._vel[node]
                vel[outside] = self._vel[node]
                acc[outside] = 0.0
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


def _triangle_wander(d_ref: float = 3.0, dz: float = 0.0, seed: int = 0, duration: float = 60.0,
                     speed_mean: float = 3.0, speed_std: float = 0.6, accel: float = 0.8,
                     accel_frac: float = 0.25, decel_frac: float = 0.3, dv_min: float = 0.5,
                     curvature_mean: float = 0.1, curvature_std: float = 0.06, turn_hold: float = 4.0,
                     turn_blend: float = 1.5, altitude: float = 3.0, climb: float = 0.3) -> Scenario:  # fmt: skip
    """Triangle of side ``d_ref`` on a :class:`Wander` path; UAV 0 raised by ``dz`` [m] above the other two
    (offsets keep their centroid at the centre, so ``z_0 = z_c + 2 dz / 3``, ``z_1 = z_2 = z_c - dz / 3``)."""
    centre = Wander(
        seed=int(seed), duration=duration, speed_mean=speed_mean, speed_std=speed_std, accel=accel,
        accel_frac=accel_frac, decel_frac=decel_frac, dv_min=dv_min, curvature_mean=curvature_mean,
        curvature_std=curvature_std, turn_hold=turn_hold, turn_blend=turn_blend, altitude=altitude,
        climb=climb, min_altitude=1.0 + max(dz, 0.0) / 3.0,
    )  # fmt: skip
    off = triangle_offsets(d_ref)
    off[:, 2] = np.array([2.0, -1.0, -1.0]) * dz / 3.0
    return Scenario("triangle-wander", FormationReference(centre, off), duration, d_ref)


SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "triangle-hover": _triangle_hover,
    "triangle-circle": _triangle_circle,
    "triangle-line": _triangle_line,
    "triangle-lemniscate": _triangle_lemniscate,
    "triangle-swap": _triangle_swap,
    "grid-hover": _grid_hover,
    "grid-circle": _grid_circle,
    "triangle-wander": _triangle_wander,
}


def make_scenario(name: str, **kwargs: float) -> Scenario:
    """Build scenario ``name`` with factory keyword overrides (unknown keywords raise TypeError naming them)."""
    if name not in SCENARIOS:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join(sorted(SCENARIOS))}")
    return SCENARIOS[name](**kwargs)
