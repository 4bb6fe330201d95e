"""In-process runner: the same :class:`sim.core.Simulator` and :class:`agents.drone.DroneAgent` classes as
the processes, stepped in lockstep without any bus. Used for dataset generation, sweeps and the test that
lockstep over Zenoh gives the same trajectories. Plans go through each receiver's own
:class:`agents.inbox.PlanInbox` (same link emulation, same seeds) exactly as in the agent process.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from agents.drone import DroneAgent
from agents.sim_vehicle import HoldSafe, command_for, vehicle_state
from sim.core import Simulator
from swarmrt.config import RunConfig


@dataclass
class RunRecord:
    """Per-tick arrays of a run. t (K,), pos/vel (K, M, 3), ref (K, M, 3), force (K, M, 3), residual (K, M, 3)
    true residual over the period that starts at t_k, delta_hat (K, M, 3) the agents' forecast of it (row 0 of
    their residual forecast; zeros for the nominal model and during the model's warm-up), status (K, M).

    ``pos``/``vel`` are what the agents were given (the vehicles' estimates: noisy and delayed when
    ``sim.disturbances.sensor`` is on); ``true_pos``/``true_vel`` (K, M, 3) are the true states at t_k, which
    tracking and separation are scored on (equal to ``pos``/``vel`` when the sensor model is off)."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    ref: np.ndarray
    force: np.ndarray
    residual: np.ndarray
    status: np.ndarray
    delta_hat: np.ndarray
    agents: list[DroneAgent] = field(default_factory=list)
    wall_s: float = 0.0
    true_pos: np.ndarray | None = None
    true_vel: np.ndarray | None = None
    # (K, M, N, 3) the forecast the NMPC used, its last row held to the horizon N as the NMPC does (0: none)
    forecast: np.ndarray | None = None


def run_inprocess(cfg: RunConfig, steps: int | None = None, progress=None, idle_s: float = 0.0) -> RunRecord:
    """Lockstep run of ``cfg`` for ``steps`` ticks (default the config's). ``idle_s`` [s] > 0 sleeps before each
    agent's tick (benchmarks only: an agent process waits between ticks and wakes cold, the runner does not)."""
    sim = Simulator(cfg)
    agents = [DroneAgent(i, cfg, sim.scenario) for i in range(sim.n_uav)]
    K, M = steps or cfg.steps, sim.n_uav
    guard = HoldSafe.of(cfg)  # the processes' SimBusVehicle guard, so the runners stay bit-equal
    t, pos, vel = np.zeros(K), np.zeros((K, M, 3)), np.zeros((K, M, 3))
    ref, force, resid = np.zeros((K, M, 3)), np.zeros((K, M, 3)), np.zeros((K, M, 3))
    status = np.empty((K, M), dtype=object)
    delta_hat = np.zeros((K, M, 3))
    true_pos, true_vel = np.zeros((K, M, 3)), np.zeros((K, M, 3))
    forecast = np.zeros((K, M, cfg.nmpc.horizon, 3))
    wall = time.perf_counter()
    for k in range(K):
        states = sim.states()
        t[k] = sim.t
        true_pos[k], true_vel[k] = sim.world.state[:, :3], sim.world.state[:, 3:6]
        outs = []
        for i, a in enumerate(agents):
            if idle_s > 0:
                time.sleep(idle_s)
            outs.append(a.tick(vehicle_state(states[i])))
        cmds = {
            i: command_for(o.setpoint, i, a.src, np.asarray(states[i].vel, float), guard)
            for (i, o), a in zip(enumerate(outs), agents, strict=True)
        }
        for i, o in enumerate(outs):
            pos[k, i], vel[k, i] = states[i].pos, states[i].vel
            ref[k, i] = agents[i].reference(sim.t)[0, :3]
            force[k, i], status[k, i] = cmds[i].force, cmds[i].status
            if agents[i].last_delta is not None:
                delta_hat[k, i] = agents[i].last_delta[0]
                d = agents[i].last_delta[: cfg.nmpc.horizon]
                forecast[k, i, : len(d)], forecast[k, i, len(d) :] = d, d[-1]  # held, as the NMPC holds it
            if o.plan is not None:
                for a in agents:
                    if i in a.neighbours:
                        a.inbox.put(o.plan)
        sim.step(cmds)
        resid[k] = sim.world.last_residual
        if progress is not None:
            progress(k)
    wall = time.perf_counter() - wall
    return RunRecord(
        t, pos, vel, ref, force, resid, status, delta_hat, agents, wall, true_pos, true_vel, forecast
    )
