"""Second-round aerodynamics: a position-keyed wind field, quadratic drag and thrust-dependent rotor drag.

World frame ENU (z up), SI units; M UAVs, positions and velocities (M, 3).

:class:`WindField` (``sim.disturbances.wind_field``) -- the mean wind at a position, beside the uniform
Ornstein-Uhlenbeck gusts of :class:`sim.disturbances.GustWind` (the air velocity is their sum)::

    w(p) = U(z) (1 - deficit W(p)) d - downdraft W(p) e_z,     U(z) = ref_speed (max(z, z_min) / z_ref)^alpha

with ``d`` the horizontal direction the wind blows to (``direction_deg`` from +x). ``W`` in [0, 1] is a
building's wake: with the building's centre c, radius R, height H, ``s = (p - c) . d`` downstream and ``q`` the
lateral offset, ``W = f(s) exp(-(q / (R (1 + max(s, 0) / L)))^2) h(z)``, ``f = exp(-s / L)`` downstream
(``L = wake_length``) and ``exp(-(s / R)^2)`` upstream, ``h = 1`` below H and ``exp(-((z - H) / (0.3 H))^2)``
above. Defaults: 3 m/s at 10 m, alpha 0.25 (2.0 m/s at 2 m, 1.7 m/s at 1 m), a 3 m-radius, 8 m-high building
at (-12, 0) whose wake (e-folding 15 m downstream) removes 80 % of the wind and adds a 0.5 m/s downdraft in
its core; at the origin, 12 m downstream, 45 % of that (magnitudes: ``python -m swarmrt.bench.regime``).

:class:`AeroDrag` (``sim.disturbances.aero``) -- on the air-relative velocity ``r = v - w`` (w: gusts + field)::

    F = -c * |r| * r  (per axis)  -  rotor (|u| / (m_bar g0)) (r - (r . b) b),     b = u / |u|

the quadratic (form) drag, and the rotor drag (blade flapping / induced drag) in the rotor plane, which grows
with the thrust ``|u|`` of the applied force (the lagged one when the actuator lag is on). Defaults: c = (0.04,
0.04, 0.06) N s^2/m^2 (0.64 N at 4 m/s horizontally), rotor 0.3 N s/m at hover thrust (1.2 N at 4 m/s).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from swarmrt.config.disturbances import AeroConfig, WindFieldConfig

AirVelocity = Callable[[np.ndarray], np.ndarray]  # positions (M, 3) [m] -> air velocity (M, 3) [m/s]


class WindField:
    """Mean wind keyed by position; ``velocity(pos (M, 3)) -> (M, 3)`` [m/s]. Deterministic."""

    def __init__(self, cfg: WindFieldConfig) -> None:
        self.cfg = cfg
        a = np.radians(cfg.direction_deg)
        self.d = np.array([np.cos(a), np.sin(a), 0.0])
        self.n = np.array([-np.sin(a), np.cos(a), 0.0])
        self.c = np.array([*cfg.building_xy, 0.0])

    def speed(self, z: np.ndarray) -> np.ndarray:
        """Shear profile U(z) (M,) [m/s] for heights z (M,) [m]."""
        c = self.cfg
        return c.ref_speed * (np.maximum(z, c.z_min) / c.z_ref) ** c.shear_alpha

    def wake(self, pos: np.ndarray) -> np.ndarray:
        """Building-wake weight W (M,) in [0, 1] at positions (M, 3)."""
        c = self.cfg
        if c.building_radius <= 0.0:
            return np.zeros(pos.shape[0])
        rel = pos - self.c
        s, q, z = rel @ self.d, rel @ self.n, pos[:, 2]
        along = np.where(
            s >= 0.0, np.exp(-np.maximum(s, 0.0) / c.wake_length), np.exp(-((s / c.building_radius) ** 2))
        )
        width = c.building_radius * (1.0 + np.maximum(s, 0.0) / c.wake_length)
        above = np.maximum(z - c.building_height, 0.0) / (0.3 * c.building_height)
        return along * np.exp(-((q / width) ** 2)) * np.exp(-(above**2))

    def velocity(self, pos: np.ndarray) -> np.ndarray:
        pos = np.asarray(pos, dtype=float)
        w = self.wake(pos)
        out = (self.speed(pos[:, 2]) * (1.0 - self.cfg.wake_deficit * w))[:, None] * self.d
        out[:, 2] -= self.cfg.wake_downdraft * w
        return out


class AeroDrag:
    """Quadratic + rotor drag (M, 3) [N] on the air-relative velocity; equation in the module docstring."""

    state_dependent = True
    substep_varying = False

    def __init__(self, cfg: AeroConfig, air: AirVelocity | None, hover_thrust_n: float) -> None:
        self.c = np.asarray(cfg.quadratic, dtype=float)
        self.rotor = float(cfg.rotor)
        self.air = air
        self.hover = float(hover_thrust_n)

    def start_tick(self) -> None:
        pass

    def advance(self, h: float) -> None:
        pass

    def force(self, t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray) -> np.ndarray:
        r = vel if self.air is None else vel - self.air(pos)
        f = -self.c * np.abs(r) * r
        if self.rotor > 0.0:
            thrust = np.linalg.norm(u, axis=1)
            b = np.divide(u, thrust[:, None], out=np.zeros_like(u), where=thrust[:, None] > 0.0)
            perp = r - np.sum(r * b, axis=1, keepdims=True) * b
            f = f - (self.rotor * thrust / self.hover)[:, None] * perp
        return f
