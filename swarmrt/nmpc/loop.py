"""In-process closed loop of M local controllers on the numpy twin (no bus, no processes).

Used by ``swarmrt bench nmpc`` and the tests. Each tick k (time ``t_k = k dt``) every UAV i solves its
local problem with the plans its neighbours broadcast at tick k-1 (time-stamped ``t_{k-1}``, so they are
sampled one tick later than they were made: the controller shifts them by their age), then all UAVs are
advanced by the exact-ZOH twin ``swarmrt.dynamics.step_np`` with an optional true residual force.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from swarmrt.dynamics import PointMassParams, step_np
from swarmrt.neighbours import NeighbourInput
from swarmrt.nmpc.config import NmpcConfig
from swarmrt.nmpc.controller import NmpcController
from swarmrt.trajectory import Trajectory4D

# reference(i, times (K,)) -> (K, 6) position and velocity of UAV i
Reference = Callable[[int, np.ndarray], np.ndarray]


@dataclass
class LoopResult:
    t: np.ndarray  # (K,) [s]
    pos: np.ndarray  # (K, M, 3) [m] true positions at t_k (before the command of tick k)
    ref: np.ndarray  # (K, M, 3) [m]
    solve_ms: np.ndarray  # (K, M)
    status: np.ndarray  # (K, M) str
    failures: int
    d_ref: np.ndarray  # (M, M) desired pair distance (0 where unconstrained)


def run_loop(cfg: NmpcConfig, reference: Reference, n_uav: int, steps: int, d_ref: np.ndarray,
             neighbours_of: Callable[[int], list[int]] | None = None,
             true_residual: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
             known_residual: np.ndarray | None = None, x0: np.ndarray | None = None) -> LoopResult:
    """Runs ``steps`` ticks. d_ref (M, M); neighbours_of(i) -> ids (default: all others);
    true_residual(x (M,6), u (M,3)) -> (M,3) force [N]; known_residual (M, 3) fed to the controllers."""
    dt, N = cfg.dt, cfg.horizon
    params = PointMassParams(cfg.mass, cfg.g0)
    ctrls = [NmpcController(cfg) for _ in range(n_uav)]
    nbrs = neighbours_of or (lambda i: [j for j in range(n_uav) if j != i])
    grid = dt * np.arange(N + 1)
    if x0 is None:
        x = np.stack([reference(i, np.zeros(1))[0] for i in range(n_uav)])
    else:
        x = np.array(x0, dtype=float)
    plans: list[Trajectory4D | None] = [None] * n_uav
    K = steps
    out_pos, out_ref = np.zeros((K, n_uav, 3)), np.zeros((K, n_uav, 3))
    solve, status = np.zeros((K, n_uav)), np.empty((K, n_uav), dtype=object)
    for k in range(K):
        t = k * dt
        u = np.zeros((n_uav, 3))
        new_plans: list[Trajectory4D | None] = [None] * n_uav
        for i, c in enumerate(ctrls):
            x_ref = reference(i, t + grid)
            nb = [NeighbourInput(j, plans[j], d_ref[i, j] if d_ref[i, j] > 0 else None, x[j, :3], t)
                  for j in nbrs(i)]
            delta = None if known_residual is None else known_residual[i][None, :]
            r = c.step(t, x[i], x_ref, nb, delta)
            u[i], solve[k, i], status[k, i] = r.u0, r.solve_ms, r.status
            if np.all(np.isfinite(r.x_plan)):
                new_plans[i] = Trajectory4D.from_grid(t, dt, r.x_plan[:, :3], r.x_plan[:, 3:6])
            out_ref[k, i] = x_ref[0, :3]
        out_pos[k] = x[:, :3]
        plans = new_plans
        d_true = np.zeros((n_uav, 3)) if true_residual is None else true_residual(x, u)
        x = step_np(params, x, u, d_true, dt)
    return LoopResult(dt * np.arange(K), out_pos, out_ref, solve, status,
                      sum(c.stats.failures for c in ctrls), d_ref)
