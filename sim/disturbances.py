"""Switchable "truth" effects the nominal model (:mod:`swarmrt.dynamics`) misses.

World frame ENU (z up), SI units. For M UAVs the true translational dynamics integrated by
:class:`sim.world.World` are::

    m_true_i * p_i'' = u_i + F_i(t, p_i, v_i, u_i) + m_true_i * g

where ``F`` (M, 3) [N] is the sum of the enabled force effects below and ``m_true`` (M,) comes from
:class:`MassMismatch`. Effects (each configured by a pydantic model of :mod:`swarmrt.config.disturbances`):

* :class:`MassMismatch` -- ``m_true = m_bar * (1 + mass_error + mass_error_std * xi_i)``, xi_i ~ N(0, 1)
  drawn once per UAV; thrust gain error as the force ``F = (thrust_gain - 1) * u`` (so the applied force is
  ``thrust_gain * u``). Defaults: mass_error 0.05, mass_error_std 0, thrust_gain 1.
* :class:`GustWind` -- wind velocity ``w(t) = w_mean + g(t)``; each axis of ``g`` is an Ornstein-Uhlenbeck
  process ``dg = -g/tau dt + sigma sqrt(2/tau) dW`` (stationary std ``sigma``), propagated exactly over a
  substep h: ``g+ = g e^{-h/tau} + sigma sqrt(1 - e^{-2h/tau}) xi``. One process shared by all UAVs (spatially
  uniform field) unless ``shared=False``. Defaults: mean (1, 0, 0) m/s, sigma 0.5 m/s, tau 2 s. The wind has
  no force of its own: it acts through :class:`AirDrag` (the config rejects wind without drag).
* :class:`AirDrag` -- linear rotor drag on the air-relative velocity ``F = -k ⊙ (v - w)``, per-axis ``k``
  [N s/m] (default 0.1); ``w = 0`` when wind is off, i.e. plain rotor drag ``F = -k ⊙ v``.
* :class:`ForceNoise` -- i.i.d. force noise per UAV and axis, Gaussian with std ``std`` [N] (default 0.2) or
  Cauchy with scale ``std`` (heavy tails, paper Fig. 5), optionally clipped to ``|F| <= clip``; held constant
  and resampled at each control tick (``resample="tick"``, default) or each substep (``"substep"``).
* :class:`Downwash` -- rotor-wake / proximity interaction between UAVs (in the spirit of Neural-Swarm),
  deterministic and state-dependent (it reads every UAV's position). For each pair (i, j), with
  ``r_xy = ||(p_j - p_i)_xy||`` and ``dz = z_j - z_i``, a UAV j ABOVE i (``dz > 0``) pushes i down::

      F_i,z  = -sum_{j: dz > 0} amplitude * exp(-(r_xy / width)^2) * (1 - exp(-(dz / onset)^2))
                                  / (1 + (dz / height)^2)
      F_i,xy = +sum_{j != i} repulsion * exp(-(r / repulsion_width)^2) * (p_i - p_j)_xy / r_xy

  (``r = ||p_j - p_i||``). The onset factor makes the force continuous at dz = 0: two UAVs at the same
  height do not push each other down, whichever is a few mm higher. The optional horizontal term pushes close
  neighbours apart (0 when r_xy = 0). Off by default; defaults when enabled: amplitude 2 N, width 0.6 m,
  height 1 m, onset 0.1 m, repulsion 0 N, repulsion width 0.5 m -- ~20 % of a 1 kg UAV's weight directly
  under a neighbour. With ``tau_rise`` / ``tau_decay`` > 0 the force follows this static field through a
  first-order filter (:class:`sim.wake.WakeLag`): a wake that rises and fades as UAVs pass.
* :class:`sim.aero.WindField` -- a position-keyed mean wind (shear with height, a building's wake), added to
  the gusts; it acts through the drags. :class:`sim.aero.AeroDrag` -- quadratic drag and rotor drag growing
  with thrust, on the air-relative velocity.

Not forces, handled by the world: sensor noise and delay (:mod:`sim.sensing`), actuator lag
(:mod:`sim.actuator`; the effects then see the applied force as ``u``).

Contract used by the world, per control period: ``start_tick()`` once, then for each substep of length h any
number of ``force(t, pos, vel, u)`` calls (stochastic state is held within a substep) followed by
``advance(h)``; before the substep ``pre_substep(t, pos, vel, u)`` gives the effects with their own dynamics
(those defining it: the wake filter) the state at the substep's start; ``pos``/``vel`` are ALL UAVs' states (M, 3), so interaction effects see the whole swarm (the
world's RK4 stages pass the stage state of every UAV). New effects implement :class:`Effect` and are added with
:meth:`Disturbances.add`. Every random draw comes from a child of the seed, one stream per effect, so switching
one effect on or off does not change the others' draws.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from sim.aero import AeroDrag, WindField
from sim.wake import WakeLag
from swarmrt.config.disturbances import (
    DisturbanceConfig,
    DownwashConfig,
    DragConfig,
    ForceNoiseConfig,
    MassConfig,
    WindConfig,
)

__all__ = ["AirDrag", "Disturbances", "Downwash", "Effect", "ForceNoise", "GustWind", "MassMismatch"]


class Effect(Protocol):
    """Extension point: one force effect on M UAVs. ``force`` returns (M, 3) [N]."""

    state_dependent: bool  # force depends on t, pos or vel (world then integrates with RK4)
    substep_varying: bool  # stochastic state changes between substeps of one tick

    def start_tick(self) -> None: ...

    def advance(self, h: float) -> None: ...

    def force(self, t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray) -> np.ndarray: ...


class MassMismatch:
    """True mass (M,) [kg] and thrust-gain error force ``(thrust_gain - 1) u``; see module docstring."""

    state_dependent = False
    substep_varying = False

    def __init__(self, cfg: MassConfig, n_uav: int, nominal_mass: float, rng: np.random.Generator) -> None:
        rel = cfg.mass_error + cfg.mass_error_std * rng.standard_normal(n_uav)
        if np.any(rel <= -1.0):
            raise ValueError("mass.mass_error_std draw gave a non-positive true mass")
        self.true_mass = nominal_mass * (1.0 + rel)  # (M,)
        self.thrust_gain = cfg.thrust_gain

    def start_tick(self) -> None:
        pass

    def advance(self, h: float) -> None:
        pass

    def force(self, t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray) -> np.ndarray:
        return (self.thrust_gain - 1.0) * u


class GustWind:
    """Mean wind + per-axis OU gusts; ``velocity`` (M, 3) [m/s]. Not a force (see :class:`AirDrag`)."""

    def __init__(self, cfg: WindConfig, n_uav: int, rng: np.random.Generator) -> None:
        self.mean = np.asarray(cfg.mean, dtype=float)
        self.sigma = np.asarray(cfg.sigma, dtype=float)
        self.tau = cfg.tau
        self._n = n_uav
        self._rng = rng
        rows = 1 if cfg.shared else n_uav
        self.gust = (
            self.sigma * rng.standard_normal((rows, 3)) if cfg.stationary_start else np.zeros((rows, 3))
        )

    @property
    def velocity(self) -> np.ndarray:
        return np.broadcast_to(self.mean + self.gust, (self._n, 3))

    def advance(self, h: float) -> None:
        phi = np.exp(-h / self.tau)
        xi = self._rng.standard_normal(self.gust.shape)
        self.gust = phi * self.gust + self.sigma * np.sqrt(1.0 - phi * phi) * xi


class AirDrag:
    """Linear drag on air-relative velocity ``F = -k ⊙ (v - w)``, (M, 3) [N]."""

    state_dependent = True
    substep_varying = False  # the wind it reads is advanced by :class:`Disturbances`

    def __init__(self, cfg: DragConfig, wind: GustWind | None, air=None) -> None:
        self.k = np.asarray(cfg.k, dtype=float)
        self.wind = wind
        self.air = air  # positions (M, 3) -> air velocity (M, 3) when the wind field is on, else None

    def start_tick(self) -> None:
        pass

    def advance(self, h: float) -> None:
        pass

    def force(self, t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self.air is not None:
            return -self.k * (vel - self.air(pos))
        rel = vel if self.wind is None else vel - self.wind.velocity
        return -self.k * rel


class ForceNoise:
    """Gaussian / Cauchy force noise (M, 3) [N], held over a tick or a substep; see module docstring."""

    state_dependent = False

    def __init__(self, cfg: ForceNoiseConfig, n_uav: int, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.std = np.asarray(cfg.std, dtype=float)
        self.substep_varying = cfg.resample == "substep"
        self._n = n_uav
        self._rng = rng
        self.value = self._draw()

    def _draw(self) -> np.ndarray:
        shape = (self._n, 3)
        z = (
            self._rng.standard_cauchy(shape)
            if self.cfg.distribution == "cauchy"
            else self._rng.standard_normal(shape)
        )
        f = self.std * z
        return f if self.cfg.clip is None else np.clip(f, -self.cfg.clip, self.cfg.clip)

    def start_tick(self) -> None:
        if not self.substep_varying:
            self.value = self._draw()

    def advance(self, h: float) -> None:
        if self.substep_varying:
            self.value = self._draw()

    def force(self, t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.value


class Downwash:
    """Inter-UAV downwash + optional horizontal repulsion, (M, 3) [N]; equation in the module docstring."""

    state_dependent = True
    substep_varying = False

    def __init__(self, cfg: DownwashConfig) -> None:
        self.cfg = cfg

    def start_tick(self) -> None:
        pass

    def advance(self, h: float) -> None:
        pass

    def force(self, t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.static(pos)

    def static(self, pos: np.ndarray) -> np.ndarray:
        """The static field (M, 3) [N] at positions (M, 3) [m]."""
        c = self.cfg
        pos = np.asarray(pos, dtype=float)
        d = pos[None, :, :] - pos[:, None, :]  # d[i, j] = p_j - p_i, (M, M, 3)
        r_xy2 = d[..., 0] ** 2 + d[..., 1] ** 2
        dz = d[..., 2]
        out = np.zeros_like(pos)
        above = dz > 0.0  # j above i (the diagonal has dz == 0 and is excluded)
        g = (1.0 - np.exp(-((dz / c.onset) ** 2))) / (1.0 + (dz / c.height) ** 2)
        wake = c.amplitude * np.exp(-r_xy2 / c.width**2) * g
        out[:, 2] = -np.sum(np.where(above, wake, 0.0), axis=1)
        if c.repulsion > 0.0:
            r_xy = np.sqrt(r_xy2)
            mag = c.repulsion * np.exp(-(r_xy2 + dz**2) / c.repulsion_width**2)
            ok = r_xy > 1e-9
            scale = np.where(ok, mag / np.where(ok, r_xy, 1.0), 0.0)
            out[:, :2] = -np.sum(scale[..., None] * d[..., :2], axis=1)
        return out


class Disturbances:
    """The enabled effects for M UAVs; ``force(t, pos (M,3), vel (M,3), u (M,3)) -> (M,3)`` [N].

    ``true_mass`` (M,) [kg]; ``wind_velocity`` (M, 3) [m/s] (the uniform gusts; zeros without wind; the
    field's part is :meth:`air_velocity`). ``rng`` is an int seed, a numpy Generator (child streams are spawned
    from it) or None (fresh entropy). ``g0`` [m/s^2] sets the hover thrust the rotor drag scales with.
    """

    def __init__(
        self,
        cfg: DisturbanceConfig,
        n_uav: int,
        nominal_mass: float,
        rng: int | np.random.Generator | None = 0,
        g0: float = 9.81,
    ) -> None:
        self.cfg = cfg
        self.n_uav = n_uav
        r_mass, r_wind, r_noise, self._r_extra = np.random.default_rng(rng).spawn(4)
        self.effects: list[Effect] = []
        self.wind: GustWind | None = None
        self.true_mass = np.full(n_uav, float(nominal_mass))
        if cfg.mass.enabled:
            mm = MassMismatch(cfg.mass, n_uav, nominal_mass, r_mass)
            self.true_mass = mm.true_mass
            if mm.thrust_gain != 1.0:
                self.effects.append(mm)
        if cfg.wind.enabled:
            self.wind = GustWind(cfg.wind, n_uav, r_wind)
        self.field = WindField(cfg.wind_field) if cfg.wind_field.enabled else None
        air = None if self.field is None else self.air_velocity
        if cfg.drag.enabled:
            self.effects.append(AirDrag(cfg.drag, self.wind, air))
        if cfg.aero.enabled:
            still = self.field is None and self.wind is None
            self.effects.append(AeroDrag(cfg.aero, None if still else self.air_velocity, nominal_mass * g0))
        if cfg.noise.enabled:
            self.effects.append(ForceNoise(cfg.noise, n_uav, r_noise))
        if cfg.downwash.enabled:  # deterministic: no random stream
            dw = Downwash(cfg.downwash)
            c = cfg.downwash
            dynamic = c.tau_rise > 0.0 or c.tau_decay > 0.0
            self.effects.append(WakeLag(dw.static, n_uav, c.tau_rise, c.tau_decay) if dynamic else dw)
        self._pre = [e for e in self.effects if hasattr(e, "pre_substep")]

    def add(self, effect: Effect) -> None:
        """Register an extra effect (extension point for downwash etc.)."""
        self.effects.append(effect)

    def spawn_rng(self) -> np.random.Generator:
        """A fresh deterministic child stream for an extra effect."""
        return self._r_extra.spawn(1)[0]

    @property
    def active(self) -> bool:
        """False when the truth equals the nominal model exactly (no force effect, true mass == nominal)."""
        return bool(self.effects) or self.cfg.mass.enabled

    @property
    def constant_over_tick(self) -> bool:
        """True when the total force is constant over a control period (exact ZOH over dt applies)."""
        return not any(e.state_dependent or e.substep_varying for e in self.effects)

    @property
    def state_dependent(self) -> bool:
        return any(e.state_dependent for e in self.effects)

    @property
    def wind_velocity(self) -> np.ndarray:
        return np.zeros((self.n_uav, 3)) if self.wind is None else np.array(self.wind.velocity)

    def air_velocity(self, pos: np.ndarray) -> np.ndarray:
        """Air velocity (M, 3) [m/s] at positions (M, 3): the uniform gusts plus the wind field."""
        w = np.zeros((self.n_uav, 3)) if self.wind is None else self.wind.velocity
        return w if self.field is None else w + self.field.velocity(pos)

    def start_tick(self) -> None:
        for e in self.effects:
            e.start_tick()

    def pre_substep(self, t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray) -> None:
        """The state (M, 3 each) at a substep's start, for the effects with dynamics of their own."""
        for e in self._pre:
            e.pre_substep(t, pos, vel, u)

    def advance(self, h: float) -> None:
        if self.wind is not None:
            self.wind.advance(h)
        for e in self.effects:
            e.advance(h)

    def force(self, t: float, pos: np.ndarray, vel: np.ndarray, u: np.ndarray) -> np.ndarray:
        total = np.zeros((self.n_uav, 3))
        for e in self.effects:
            total = total + e.force(t, pos, vel, u)
        return total
