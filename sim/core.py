"""``Simulator``: the sim's compute, without I/O. :mod:`sim.server` puts it on the bus; the in-process
runner calls it directly. Tick k: ``states()`` gives every UAV's :class:`DroneState` at ``t_k``;
``step(commands)`` applies the forces (ZOH) and integrates the true dynamics to ``t_{k+1}``. A UAV whose
command is missing keeps its last one (all start at hover); once commands have been missing for
``sim.failsafe_after_s`` it hovers (gravity compensation only), like a flight controller's offboard-loss
failsafe, until commands come back."""

from __future__ import annotations

import numpy as np

from bus_schemas import Command, DroneState, Header
from sim.world import World
from swarmrt.config import RunConfig
from swarmrt.dynamics import PointMassParams


class Simulator:
    def __init__(self, cfg: RunConfig) -> None:
        self.cfg = cfg
        self.scenario = cfg.build_scenario()
        params = PointMassParams(cfg.nmpc.mass, cfg.nmpc.g0)
        self.world = World(
            params,
            cfg.sim.disturbances,
            self.scenario.n_uav,
            cfg.nmpc.dt,
            cfg.sim.substeps,
            cfg.seed,
            self._x0(),
        )
        self.n_uav = self.scenario.n_uav
        self.hover = params.hover_force()
        self.u = np.tile(self.hover, (self.n_uav, 1))
        self.held = 0  # commands that were missing and held
        self.failsafe_ticks = 0  # UAV-ticks flown on the hover failsafe
        self._missing = np.zeros(self.n_uav, dtype=int)
        self._failsafe_after = int(np.ceil(cfg.sim.failsafe_after_s / cfg.nmpc.dt))

    def _x0(self) -> np.ndarray:
        """Start states (M, 6): the scenario's, positions jittered by ``sim.x0_jitter`` (seeded)."""
        x0 = np.array(self.scenario.x0(), dtype=float)
        if self.cfg.sim.x0_jitter > 0:
            rng = np.random.default_rng([int(self.cfg.seed), 0x5EED])
            x0[:, :3] += rng.normal(0.0, self.cfg.sim.x0_jitter, (x0.shape[0], 3))
        return x0

    @property
    def k(self) -> int:
        return self.world.k

    @property
    def t(self) -> float:
        return self.world.t

    def states(self) -> list[DroneState]:
        x, a = self.world.measured_state, self.world.acc
        k, t = self.world.k, self.world.t
        return [
            DroneState(
                header=Header(src="sim", seq=k, stamp=t),
                uav=i,
                k=k,
                t=t,
                pos=tuple(map(float, x[i, :3])),
                vel=tuple(map(float, x[i, 3:6])),
                acc=tuple(map(float, a[i])),
            )
            for i in range(self.n_uav)
        ]

    def step(self, commands: dict[int, Command]) -> None:
        for i in range(self.n_uav):
            c = commands.get(i)
            if c is None:
                self._missing[i] += 1
                if self._missing[i] > self._failsafe_after:
                    self.u[i] = self.hover
                    self.failsafe_ticks += 1
                else:
                    self.held += 1
            else:
                self._missing[i] = 0
                self.u[i] = c.force
        self.world.step(self.u)
