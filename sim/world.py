"""``World``: M point-mass UAVs integrated under the TRUE dynamics (nominal model + :mod:`sim.disturbances`).

World frame ENU (z up), SI units. Per UAV i::

    m_true_i * p_i'' = u_i + F_i(t, p_i, v_i, u_i) + m_true_i * g,      g = (0, 0, -g0)

``u`` (M, 3) [N] is the commanded force with gravity NOT included (as in :mod:`swarmrt.dynamics`), held
constant over one control period ``dt`` (zero-order hold). The period is split into ``substeps`` substeps of
``h = dt / substeps``; stochastic disturbances are held within a substep and advanced after it.

Integration, exact where possible:

* no disturbance at all (preset ``"none"``): one :func:`swarmrt.dynamics.step_np` over ``dt`` -- the world is
  the nominal model bit for bit;
* force constant over the period (mass / thrust-gain mismatch, force noise resampled per tick): exact ZOH
  over ``dt`` with the true acceleration;
* otherwise (drag, wind, per-substep noise, extra effects, actuator lag): classical RK4 per substep.

Actuator lag (``dist_cfg.actuator``, off by default; :mod:`sim.actuator`): the force applied is the commanded
``u`` through a first-order lag, evaluated at every RK4 stage; the effects see the applied force.

Residual as the NMPC sees it (paper eq. 5, nominal mass ``m_bar``): over the last period,
``m_bar * a_mean = u - delta + m_bar * g`` with ``a_mean = (v_{k+1} - v_k) / dt``, so
``last_residual = u + m_bar * g - m_bar * a_mean`` (M, 3) [N]. Feeding ``delta = last_residual`` to
``step_np`` reproduces ``v_{k+1}`` exactly (position only to O(dt^2) of the in-period variation).

Sensor noise and delay (``dist_cfg.sensor``, or the ``sensor`` argument; off by default; :mod:`sim.sensing`)
only affect :attr:`World.measured_state` and :attr:`World.measured_acc`; ``state``, ``acc`` and the residual
are always the truth. Everything is deterministic given ``seed``.
"""

from __future__ import annotations

import numpy as np

from sim.actuator import ActuatorLag
from sim.disturbances import Disturbances
from sim.sensing import Sensor
from swarmrt.config.disturbances import DisturbanceConfig, SensorConfig
from swarmrt.dynamics import PointMassParams, mean_acceleration, observed_residual, step_np, zoh_step

SensorNoiseConfig = SensorConfig  # the name it had here before it moved into the disturbance tree


class World:
    """M-UAV truth simulator.

    Args:
        params: nominal parameters (``mass`` is m_bar; the true mass comes from the disturbance config).
        dist_cfg: a :class:`DisturbanceConfig`, a preset name (``"none"``/``"moderate"``) or None (defaults).
        n_uav: M.
        dt: control period [s].
        substeps: integration substeps per control period.
        seed: seeds every random stream (disturbances, sensor noise).
        x0: initial state (M, 6) = (p, v) [m, m/s]; None puts every UAV at rest at the origin.
        sensor: sensor-noise config for :attr:`measured_state` (None: ``dist_cfg.sensor``).
    """

    def __init__(
        self,
        params: PointMassParams,
        dist_cfg: DisturbanceConfig | str | None = None,
        n_uav: int = 3,
        dt: float = 0.05,
        substeps: int = 10,
        seed: int = 0,
        x0: np.ndarray | None = None,
        sensor: SensorConfig | None = None,
    ) -> None:
        if n_uav < 1 or substeps < 1 or not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"World needs n_uav >= 1, substeps >= 1, dt > 0; got {n_uav}, {substeps}, {dt}")
        if dist_cfg is None:
            dist_cfg = DisturbanceConfig()
        elif isinstance(dist_cfg, str):
            dist_cfg = DisturbanceConfig.preset(dist_cfg)
        self.params = params
        self.n_uav = n_uav
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.sensor = sensor or dist_cfg.sensor
        r_dist, r_sensor = np.random.default_rng(seed).spawn(2)
        self.disturbances = Disturbances(dist_cfg, n_uav, params.mass, r_dist, params.g0)
        hover = np.tile(params.hover_force(), (n_uav, 1))  # the start-up command
        self.actuator = ActuatorLag(dist_cfg.actuator, hover) if dist_cfg.actuator.enabled else None
        self._x = np.zeros((n_uav, 6)) if x0 is None else np.array(x0, dtype=float)
        if self._x.shape != (n_uav, 6):
            raise ValueError(f"World x0 must have shape ({n_uav}, 6), got {self._x.shape}")
        self._k = 0
        self._t0 = 0.0
        self._acc = np.zeros((n_uav, 3))
        self._residual = np.zeros((n_uav, 3))
        self._sensor = Sensor(self.sensor, r_sensor, self._x, self._acc)
        self._u_last = hover

    # ------------------------------------------------------------------ read-outs

    @property
    def state(self) -> np.ndarray:
        """True state (M, 6) = (p [m], v [m/s]) at tick k (a copy)."""
        return self._x.copy()

    @property
    def measured_state(self) -> np.ndarray:
        """Published state (M, 6): ``state`` plus sensor noise drawn once per tick, ``sensor.delay_ticks`` old
        (``state`` when off)."""
        return self._sensor.state

    @property
    def measured_acc(self) -> np.ndarray:
        """Published acceleration (M, 3) [m/s^2]: ``acc`` of the tick :attr:`measured_state` is of."""
        return self._sensor.acc

    @property
    def measurement_noise(self) -> np.ndarray:
        """The sensor noise (M, 6) in :attr:`measured_state` (zeros when off); drawn from the sensor's own
        stream, so a world of the same config and seed reproduces it whatever its inputs."""
        return self._sensor.noise

    @property
    def applied_force(self) -> np.ndarray:
        """Force (M, 3) [N] the actuators apply now (the last command when there is no lag)."""
        return self._u_last.copy() if self.actuator is None else self.actuator.state.copy()

    @property
    def acc(self) -> np.ndarray:
        """Mean true acceleration (M, 3) [m/s^2] over the last period, ``(v_k - v_{k-1}) / dt``; zeros at k=0."""
        return self._acc.copy()

    @property
    def last_residual(self) -> np.ndarray:
        """True residual delta (M, 3) [N] over the last period (see module docstring); zeros at k=0."""
        return self._residual.copy()

    @property
    def true_mass(self) -> np.ndarray:
        """True masses (M,) [kg]."""
        return self.disturbances.true_mass.copy()

    @property
    def wind_velocity(self) -> np.ndarray:
        """Wind at each UAV (M, 3) [m/s] held over the coming substep."""
        return self.disturbances.wind_velocity

    @property
    def k(self) -> int:
        """Control tick index."""
        return self._k

    @property
    def t(self) -> float:
        """Simulation time [s] = k * dt."""
        return self._t0 + self._k * self.dt

    # ------------------------------------------------------------------ integration

    def _applied(self, t: float, u: np.ndarray) -> np.ndarray:
        return u if self.actuator is None else self.actuator.applied(t)

    def _accel(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        ua = self._applied(t, u)
        f = self.disturbances.force(t, x[:, 0:3], x[:, 3:6], ua)
        return (ua + f) / self.disturbances.true_mass[:, None] + self.params.gravity

    def _rk4(self, t: float, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        def f(tt: float, xx: np.ndarray) -> np.ndarray:
            return np.concatenate([xx[:, 3:6], self._accel(tt, xx, u)], axis=1)

        k1 = f(t, x)
        k2 = f(t + 0.5 * h, x + 0.5 * h * k1)
        k3 = f(t + 0.5 * h, x + 0.5 * h * k2)
        k4 = f(t + h, x + h * k3)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def step(self, u: np.ndarray) -> None:
        """Advance one control period with ``u`` (M, 3) [N] held; updates state, acc, residual, t, k."""
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n_uav, 3) or not np.all(np.isfinite(u)):
            raise ValueError(f"World.step needs a finite u of shape ({self.n_uav}, 3), got {u.shape}")
        dist, t, h = self.disturbances, self.t, self.dt / self.substeps
        x = self._x
        v0 = x[:, 3:6].copy()
        dist.start_tick()
        lag = self.actuator
        if not dist.active and lag is None:
            x = step_np(self.params, x, u, np.zeros_like(u), self.dt)
            for _ in range(self.substeps):
                dist.advance(h)
        elif dist.constant_over_tick and lag is None:
            x = zoh_step(x, self._accel(t, x, u), self.dt)
            for _ in range(self.substeps):
                dist.advance(h)
        else:
            if lag is not None:
                lag.begin(u, t)
            for s in range(self.substeps):
                ts = t + s * h
                dist.pre_substep(ts, x[:, 0:3], x[:, 3:6], self._applied(ts, u))
                x = self._rk4(ts, x, u, h)
                dist.advance(h)
            if lag is not None:
                lag.end(t + self.dt)
        self._u_last = u.copy()
        self._x = x
        self._k += 1
        self._acc = mean_acceleration(v0, x[:, 3:6], self.dt)
        self._residual = observed_residual(u, self._acc, self.params.mass, self.params.gravity)
        self._sensor.push(self._x, self._acc)
