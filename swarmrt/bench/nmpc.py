"""``swarmrt bench nmpc``: closed-loop solver benchmark of the local DNMPC, and the horizon sweep (Fig. 6).

Protocol (main run). Scenario ``polygon-circle-swap``: M UAVs fly a regular M-gon (side ``d_ref`` = 1.5 m)
whose centre moves on a circle (radius 8 m, 3 m/s, 2 m altitude); UAVs 0 and 1 swap slots twice along the
straight line between them (t = 4-7 s and 11-14 s), so the minimum-separation constraint becomes active.
Each run is an ordinary :class:`swarmrt.config.RunConfig` (default ``moderate`` disturbances, ideal links,
seed 0: identical for every solver) stepped by the in-process runner
(:func:`swarmrt.run.inprocess.run_inprocess`): the same :class:`sim.core.Simulator`,
:class:`agents.drone.DroneAgent` and :class:`agents.inbox.PlanInbox` as the processes, in lockstep. Every
agent sees its MEASURED state from the sim and its neighbours only through their broadcast plans (received
through its inbox, used one tick after they were made; a stale plan is replaced by the agent's neighbour
predictor's forecast, constant velocity by default); each agent keeps all M-1 others as neighbours. Per configuration the same
run is repeated with the default solver (GN-RTI + HPIPM), the converged reference (ipopt, tol 1e-8) and the
baseline (CasADi Opti + ipopt at its defaults). Each row's ``overrides`` reproduce it as processes with
``swarmrt run EMPTY.yaml --set ...`` (an empty config file: all defaults; same trajectories in lockstep).

Solve times are each agent's wall-clock ``perf_counter`` around the solver call
(``NmpcController.stats.solve_ms``), per UAV per tick; ``tick_ms`` / ``tick_cpu_ms`` are the whole
``DroneAgent.tick`` (inbox, neighbour alignment, residual feed, NMPC step, message build) in wall-clock and
thread CPU time. Each row records the 1-min load average before and after its run (other work on the
machine inflates the wall-clock tails). Tracking / formation RMSE and minimum separation use the runner's
recorded positions (``RunRecord.pos``: the states the sim publishes, which are the true states since the
sim has no sensor noise) against the agents' references; RMSE skips the first 1 s.

Horizon sweep (``--horizon-sweep``): scenario ``triangle-hover`` (3 UAVs hovering in a triangle of side
1.5 m at 2 m) through the same agent path, default solver, same disturbances, for ``--duration`` s per N;
steady-state tracking RMSE (after 2 s) and solve time per N.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from swarmrt.bench import machine_info
from swarmrt.config import load_config
from swarmrt.fileio import atomic_write_json
from swarmrt.metrics import constrained_pairs, formation_rmse, min_separation, summarize, tracking_rmse
from swarmrt.run.inprocess import run_inprocess

SOLVERS = ("rti", "ipopt", "opti")  # default, converged reference, baseline
CONFIGS = ((8, 3), (16, 3), (32, 3), (16, 7))  # (N, UAVs): 2 neighbours, and 6 neighbours at N = 16
HORIZONS = (4, 8, 12, 16, 24, 32, 48)  # the sweep's N
D_REF, DT = 1.5, 0.05
MAIN_SCENARIO = [
    "scenario.name=polygon-circle-swap",
    f"scenario.params.d_ref={D_REF}",
    "scenario.params.radius=8.0",
    "scenario.params.speed=3.0",
    "scenario.params.altitude=2.0",
    "scenario.params.i=0",
    "scenario.params.j=1",
    "scenario.params.t_start=4.0",
    "scenario.params.t_start2=11.0",
    "scenario.params.swap_duration=3.0",
]
SWEEP_SCENARIO = [
    "scenario.name=triangle-hover",
    f"scenario.params.d_ref={D_REF}",
    "scenario.params.altitude=2.0",
]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 3-4 min on the 2-core machine (12 closed-loop configs, 190 s of solver loops in "
        "docs/bench/nmpc.json); --horizon-sweep about 0.5 min (20 s, docs/bench/nmpc_horizon.json). Progress "
        "bar on stderr when it is a terminal."
    )
    p.add_argument("--json", type=Path, default=None, help="write results to this JSON file")
    p.add_argument(
        "--steps", type=int, default=400, help="receding-horizon steps per loop (default 400 = 20 s)"
    )
    p.add_argument("--horizon-sweep", action="store_true", help="run the Fig. 6 horizon sweep instead")
    p.add_argument(
        "--duration", type=float, default=60.0, help="sweep: hover duration per N [s] (default 60)"
    )
    p.add_argument("--png", type=Path, default=None, help="sweep: plot path (default next to --json)")
    p.add_argument("--solvers", default=",".join(SOLVERS), help="comma list from rti,ipopt,fatrop,opti")
    p.add_argument("--seed", type=int, default=0, help="disturbance seed")


def overrides(
    scenario: list[str], N: int, solver: str, steps: int, seed: int, n_uav: int | None = None
) -> list[str]:
    """The ``--set`` items of one run: scenario, every other UAV a neighbour, horizon, solver, dt = 50 ms,
    ``steps`` ticks, seed."""
    out = list(scenario) + ([f"scenario.params.n_uav={n_uav}"] if n_uav is not None else [])
    out.append("agent.max_neighbours=null")
    duration = round(steps * DT, 9)
    return out + [
        f"nmpc.horizon={N}",
        f"nmpc.solver={solver}",
        f"nmpc.dt={DT}",
        f"duration_s={duration}",
        f"seed={seed}",
    ]


def run_row(sets: list[str], skip_s: float) -> dict:
    """One closed-loop run of the config ``sets`` through the in-process runner -> one result row."""
    cfg = load_config(None, sets)
    load0 = os.getloadavg()[0]
    rec = run_inprocess(cfg)
    agents = rec.agents
    d_ref = agents[0].d_ref
    skip = int(round(skip_s / cfg.nmpc.dt))
    pairs = constrained_pairs(d_ref)
    stats = [a.ctrl.stats for a in agents]
    return {
        "N": cfg.nmpc.horizon,
        "neighbours": min(len(a.neighbours) for a in agents),
        "uavs": len(agents),
        "solver": cfg.nmpc.solver,
        "steps": int(rec.t.size),
        "solve_ms": summarize(np.concatenate([s.solve_ms for s in stats])),
        "tick_ms": summarize(np.concatenate([a.tick_ms for a in agents])),
        "tick_cpu_ms": summarize(np.concatenate([a.tick_cpu_ms for a in agents])),
        "tracking_rmse_m": tracking_rmse(rec.pos, rec.ref, skip)[0],
        "formation_rmse_m": formation_rmse(rec.pos, pairs, d_ref, skip),
        "min_separation_m": min_separation(rec.pos),
        "d_min_m": cfg.nmpc.d_min,
        "failures": int(sum(s.failures for s in stats)),
        "fallback_ticks": int(np.sum(rec.status != "ok")),
        "stale_neighbour_ticks": int(sum(s.stale_neighbours for s in stats)),
        "wall_s": rec.wall_s,
        "loadavg_1min_before": load0,
        "loadavg_1min_after": os.getloadavg()[0],
        "overrides": sets,
    }


def run_main(args: argparse.Namespace) -> dict:
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    rows = []
    jobs = [(N, M, s) for N, M in CONFIGS for s in solvers]
    for N, M, s in tqdm(jobs, desc="bench nmpc", unit="loop", file=sys.stderr, disable=None):
        rows.append(run_row(overrides(MAIN_SCENARIO, N, s, args.steps, args.seed, n_uav=M), skip_s=1.0))
    for r in rows:
        same = [q for q in rows if q["N"] == r["N"] and q["uavs"] == r["uavs"]]
        base = next((q for q in same if q["solver"] == "opti"), None)
        conv = next((q for q in same if q["solver"] == "ipopt"), None)
        r["speedup_vs_baseline"] = base["solve_ms"]["median"] / r["solve_ms"]["median"] if base else None
        r["tracking_rmse_vs_converged"] = r["tracking_rmse_m"] / conv["tracking_rmse_m"] if conv else None
    return {
        "benchmark": "nmpc",
        "protocol": __doc__.split("Horizon sweep")[0].strip(),
        "machine": machine_info("casadi solvers single-threaded"),
        "configs": rows,
    }


def run_sweep(args: argparse.Namespace) -> dict:
    rows = []
    steps = int(round(args.duration / DT))
    for N in tqdm(HORIZONS, desc="horizon sweep", unit="N", file=sys.stderr, disable=None):
        rows.append(run_row(overrides(SWEEP_SCENARIO, N, "rti", steps, args.seed), skip_s=2.0))
        rows[-1]["speedup_vs_baseline"] = None
    return {
        "benchmark": "nmpc-horizon-sweep",
        "protocol": __doc__.split("Horizon sweep")[1].strip(),
        "machine": machine_info("casadi solvers single-threaded"),
        "configs": rows,
    }


def _print(rows: list[dict]) -> None:
    hdr = (
        f"{'N':>3} {'nbrs':>4} {'solver':>6} | {'min':>6} {'median':>7} {'p90':>6} {'p99':>6} {'max':>6} ms | "
        f"{'tick':>6} ms | {'track':>6} {'form':>6} {'minsep':>6} {'fail':>4} {'speedup':>7}"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        s = r["solve_ms"]
        sp = r.get("speedup_vs_baseline")
        print(
            f"{r['N']:>3} {r['neighbours']:>4} {r['solver']:>6} | {s['min']:6.3f} {s['median']:7.3f} "
            f"{s['p90']:6.3f} {s['p99']:6.3f} {s['max']:6.2f}    | {r['tick_ms']['median']:6.3f}    | "
            f"{r['tracking_rmse_m']:6.3f} "
            f"{r['formation_rmse_m']:6.3f} {r['min_separation_m']:6.3f} {r['failures']:>4} "
            f"{'' if sp is None else f'{sp:6.1f}x':>7}"
        )
    print(f"(solve and tick median in ms, metres; d_min = {rows[0]['d_min_m']} m)")


def run(args: argparse.Namespace) -> int:
    out = run_sweep(args) if args.horizon_sweep else run_main(args)
    _print(out["configs"])
    if args.json:
        atomic_write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.horizon_sweep:
        from swarmrt.plots import plot_horizon_sweep

        png = args.png or (args.json.with_suffix(".png") if args.json else Path("horizon_sweep.png"))
        rows = out["configs"]
        plot_horizon_sweep(
            [r["N"] for r in rows],
            [r["tracking_rmse_m"] for r in rows],
            [r["solve_ms"]["median"] for r in rows],
            png,
            realtime_ms=50.0,
        )
        print(f"wrote {png}")
    return 0
