"""``Wander``: a seeded smooth random centre path whose time-mean speed and curvature equal its parameters."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmrt.scenarios.paths import PVA, _t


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
