"""``Simulator``: the sim's compute, without I/O. :mod:`sim.server` puts it on the bus; the in-process
runner calls it directly. Tick k: ``states()`` gives every UAV's :class:`DroneState` at ``t_k``;
``step(commands)`` applies the forces (ZOH) and integrates the true dynamics to ``t_{k+1}``. A UAV whose
command is missing keeps its last one (all start at hover)."""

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
            self.scenario.x0(),
        )
        self.n_uav = self.scenario.n_uav
        self.u = np.tile(params.hover_force(), (self.n_uav, 1))
        self.held = 0  # commands that were missing and held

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
                self.held += 1
            else:
                self.u[i] = c.force
        self.world.step(self.u)
