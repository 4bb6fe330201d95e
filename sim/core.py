"""``Simulator``: the sim's compute, without I/O. :mod:`sim.server` puts it on the bus; the in-process
runner calls it directly. Tick k: ``states()`` gives every UAV's :class:`DroneState` at ``t_k``;
``step(commands)`` applies the forces (ZOH) and integrates the true dynamics to ``t_{k+1}``. A UAV whose
command is missing keeps its last one (all start at hover); once commands have been missing for
``sim.failsafe_after_s`` it hovers (gravity compensation only), like a flight controller's offboard-loss
failsafe, until commands come back. Only transitions are logged (``sim.core``): a UAV's commands starting
to be held and coming back (INFO; DEBUG before its first command), the failsafe engaging (WARNING) and
releasing (INFO); never one line per tick."""

from __future__ import annotations

import logging

import numpy as np

from bus_schemas import Command, DroneState, Header
from sim.world import World
from swarmrt.config import RunConfig
from swarmrt.dynamics import PointMassParams

log = logging.getLogger(__name__)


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
                    if self._missing[i] == self._failsafe_after + 1:
                        self._log_failsafe(i)
                    self.u[i] = self.hover
                    self.failsafe_ticks += 1
                else:
                    if self._missing[i] == 1:
                        self._log_hold(i)
                    self.held += 1
            else:
                if self._missing[i]:
                    self._log_back(i)
                self._missing[i] = 0
                self.u[i] = c.force
        self.world.step(self.u)

    # transitions only (called from step on the tick where the state of UAV i changes)
    def _log_hold(self, i: int) -> None:
        k = self.world.k  # k == 0: no command yet at start-up, it hovers
        level = logging.DEBUG if k == 0 else logging.INFO
        log.log(level, "uav%d: no command for tick %d, holding its last", i, k)

    def _log_failsafe(self, i: int) -> None:
        n = int(self._missing[i])
        log.warning(
            "uav%d: no command for %d ticks (%.2f s): hover failsafe engaged", i, n, n * self.cfg.nmpc.dt
        )

    def _log_back(self, i: int) -> None:
        n, k = int(self._missing[i]), self.world.k
        if n > self._failsafe_after:
            log.info("uav%d: commands back at tick %d after %d missing ticks: failsafe released", i, k, n)
        else:
            first = k == n  # the hold began at tick 0: this is the UAV's first command
            log.log(
                logging.DEBUG if first else logging.INFO,
                "uav%d: %s at tick %d after %d held ticks",
                i,
                "first command" if first else "commands back",
                k,
                n,
            )
