"""In-process closed loop of M local controllers (no bus, no processes): the benchmark and test harness.

Each tick k (time ``t_k = k dt``) every UAV i solves its local problem with the plans its neighbours
broadcast at tick k-1 (time-stamped ``t_{k-1}``, so each is used one tick after it was made and the
controller shifts it by its age), then the plant advances all UAVs by one control period. The plant is
:class:`sim.world.World` (true dynamics with disturbances); ``World(..., dist_cfg="none")`` is exactly the
nominal model.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.world import World
from swarmrt.neighbours import NeighbourInput
from swarmrt.nmpc.config import NmpcConfig
from swarmrt.nmpc.controller import NmpcController
from swarmrt.trajectory import Trajectory4D

# reference(i, times (K,)) -> (K, 6) position and velocity of UAV i
Reference = Callable[[int, np.ndarray], np.ndarray]


@dataclass
class LoopResult:
    t: np.ndarray  # (K,) [s]
    pos: np.ndarray  # (K, M, 3) [m] true positions at t_k
    ref: np.ndarray  # (K, M, 3) [m] reference positions at t_k
    solve_ms: np.ndarray  # (K, M)
    status: np.ndarray  # (K, M) str
    failures: int


def run_loop(
    cfg: NmpcConfig,
    reference: Reference,
    plant: World,
    steps: int,
    d_ref: np.ndarray,
    neighbours_of: Callable[[int], list[int]] | None = None,
    known_residual: Callable[[int, World], np.ndarray | None] | None = None,
) -> LoopResult:
    """Runs ``steps`` ticks from the plant's current state.

    d_ref (M, M) desired pair distances (<= 0: not a formation pair); neighbours_of(i) -> ids (default all
    others); known_residual(i, plant) -> (T, 3) residual forecast handed to controller i (default none).
    """
    M, dt, N = plant.n_uav, cfg.dt, cfg.horizon
    ctrls = [NmpcController(cfg) for _ in range(M)]
    nbrs = neighbours_of or (lambda i: [j for j in range(M) if j != i])
    grid = dt * np.arange(N + 1)
    plans: list[Trajectory4D | None] = [None] * M
    pos, ref = np.zeros((steps, M, 3)), np.zeros((steps, M, 3))
    solve, status = np.zeros((steps, M)), np.empty((steps, M), dtype=object)
    for k in range(steps):
        t, x = plant.t, plant.state
        u = np.zeros((M, 3))
        new_plans: list[Trajectory4D | None] = [None] * M
        for i, c in enumerate(ctrls):
            x_ref = reference(i, t + grid)
            nb = [
                NeighbourInput(j, plans[j], d_ref[i, j] if d_ref[i, j] > 0 else None, x[j, :3], t)
                for j in nbrs(i)
            ]
            r = c.step(t, x[i], x_ref, nb, None if known_residual is None else known_residual(i, plant))
            u[i], solve[k, i], status[k, i] = r.u0, r.solve_ms, r.status
            if np.all(np.isfinite(r.x_plan)):
                new_plans[i] = Trajectory4D.from_grid(t, dt, r.x_plan[:, :3], r.x_plan[:, 3:6])
            ref[k, i] = x_ref[0, :3]
        pos[k] = x[:, :3]
        plans = new_plans
        plant.step(u)
    return LoopResult(dt * np.arange(steps), pos, ref, solve, status, sum(c.stats.failures for c in ctrls))
