"""``Sensor``: the state the agents receive -- the truth plus noise, some ticks late (an estimator's output).

Configured by :class:`swarmrt.config.disturbances.SensorConfig` (``sim.disturbances.sensor``). At each tick k
the world hands the true state x_k (M, 6) = (p [m], v [m/s]) and the period's mean acceleration a_k (M, 3)
[m/s^2]; the sensor draws ``x_k + diag(pos_std, pos_std, pos_std, vel_std, vel_std, vel_std) xi``,
xi ~ N(0, I) i.i.d. per UAV, component and tick (one draw per tick, from its own seeded stream, so a state
published twice in a tick is the same state), and returns the measurement of tick ``k - delay_ticks``
(before tick ``delay_ticks``: that of tick 0). ``acc`` is the true mean acceleration of the same delayed tick,
without noise (the agents form their residual from the velocities, not from it).

What it does to the residual an agent observes, ``Delta_obs = u + m_bar g - m_bar (v'_{k+1} - v'_k) / dt``:
white noise of std ``sqrt(2) m_bar vel_std / dt`` per axis (0.57 N for 1 kg, 0.02 m/s, 50 ms), and the
residual of ``delay_ticks`` ticks ago paired with the current command.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from swarmrt.config.disturbances import SensorConfig


class Sensor:
    """Noisy, delayed measurements of M UAVs; ``state`` (M, 6), ``acc`` (M, 3) and ``noise`` (M, 6) are copies."""

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator, x0: np.ndarray, acc0: np.ndarray) -> None:
        self.cfg = cfg
        self._rng = rng
        self._std = np.array([cfg.pos_std] * 3 + [cfg.vel_std] * 3)
        n = cfg.delay_ticks + 1 if cfg.enabled else 1
        self._buf: deque[tuple[np.ndarray, np.ndarray, np.ndarray]] = deque(maxlen=n)
        self.push(x0, acc0)

    def push(self, x: np.ndarray, acc: np.ndarray) -> None:
        """The true state (M, 6) and mean acceleration (M, 3) of a new tick."""
        if self.cfg.enabled:
            noise = self._std * self._rng.standard_normal(x.shape)
            meas = x + noise
        else:
            noise, meas = np.zeros_like(x), x.copy()
        self._buf.append((meas, np.array(acc, dtype=float), noise))

    @property
    def state(self) -> np.ndarray:
        return self._buf[0][0].copy()

    @property
    def acc(self) -> np.ndarray:
        return self._buf[0][1].copy()

    @property
    def noise(self) -> np.ndarray:
        """The noise in :attr:`state` (``state - noise`` is the true state of that tick)."""
        return self._buf[0][2].copy()
