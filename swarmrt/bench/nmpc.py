"""``swarmrt bench nmpc``: closed-loop solver benchmark of the local DNMPC, and the horizon sweep (Fig. 6).

Protocol (main run). M UAVs fly a regular M-gon (side ``d_ref`` = 1.5 m) whose centre moves on a circle
(radius 8 m, 3 m/s, 2 m altitude); UAVs 0 and 1 swap slots twice along the straight line between them
(t = 4-7 s and 11-14 s), so the minimum-separation constraint becomes active. The plant is
:class:`sim.world.World` with the ``moderate`` disturbances (seed 0: identical for every solver). Every
UAV runs its own controller; neighbour plans are exchanged in-process with one tick of delay. Per
configuration the same loop runs with the default solver (GN-RTI + HPIPM), the converged reference (ipopt,
tol 1e-8) and the baseline (CasADi Opti + ipopt at its defaults). Solve times are wall-clock
``perf_counter`` around the solver call, per UAV per tick. Tracking and formation RMSE skip the first 1 s.

Horizon sweep (``--horizon-sweep``): 3 UAVs hover in a triangle under the same disturbances for
``--duration`` s; steady-state tracking RMSE (after 2 s) and solve time per N.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from sim.world import World
from swarmrt.bench import machine_info
from swarmrt.dynamics import PointMassParams
from swarmrt.fileio import atomic_write_json
from swarmrt.metrics import constrained_pairs, formation_rmse, min_separation, summarize, tracking_rmse
from swarmrt.nmpc.config import NmpcConfig
from swarmrt.nmpc.loop import run_loop
from swarmrt.scenarios import Circle, FormationReference, Hover, polygon_offsets

SOLVERS = ("rti", "ipopt", "opti")  # default, converged reference, baseline
CONFIGS = ((8, 3), (16, 3), (32, 3), (16, 7))  # (N, UAVs): 2 neighbours, and 6 neighbours at N = 16
D_REF, DT = 1.5, 0.05


def add_arguments(p: argparse.ArgumentParser) -> None:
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


def _loop(cfg: NmpcConfig, ref: FormationReference, steps: int, seed: int, skip_s: float) -> dict:
    M = ref.n_uav
    plant = World(PointMassParams(cfg.mass, cfg.g0), "moderate", M, cfg.dt, 10, seed, ref.x0(0.0))
    d_ref = ref.d_ref()
    res = run_loop(cfg, ref.ref, plant, steps, d_ref)
    skip = int(round(skip_s / cfg.dt))
    pairs = constrained_pairs(d_ref)
    return {
        "N": cfg.horizon,
        "neighbours": M - 1,
        "uavs": M,
        "solver": cfg.solver,
        "steps": steps,
        "solve_ms": summarize(res.solve_ms.ravel()),
        "tracking_rmse_m": tracking_rmse(res.pos, res.ref, skip)[0],
        "formation_rmse_m": formation_rmse(res.pos, pairs, d_ref, skip),
        "min_separation_m": min_separation(res.pos),
        "d_min_m": cfg.d_min,
        "failures": int(res.failures),
        "fallback_ticks": int(np.sum(res.status != "ok")),
    }


def run_main(args: argparse.Namespace) -> dict:
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    rows = []
    jobs = [(N, M, s) for N, M in CONFIGS for s in solvers]
    for N, M, s in tqdm(jobs, desc="bench nmpc", unit="loop", file=sys.stderr):
        ref = FormationReference(
            Circle(8.0, 3.0, 2.0), polygon_offsets(M, D_REF), swap=[(0, 1, 4.0, 3.0), (0, 1, 11.0, 3.0)]
        )
        cfg = NmpcConfig(horizon=N, max_neighbours=M - 1, solver=s, dt=DT)
        rows.append(_loop(cfg, ref, args.steps, args.seed, skip_s=1.0))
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
    for N in tqdm((4, 8, 12, 16, 24, 32, 48), desc="horizon sweep", unit="N", file=sys.stderr):
        ref = FormationReference(Hover((0.0, 0.0, 2.0)), polygon_offsets(3, D_REF))
        cfg = NmpcConfig(horizon=N, max_neighbours=2, dt=DT)
        rows.append(_loop(cfg, ref, steps, args.seed, skip_s=2.0))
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
        f"{'track':>6} {'form':>6} {'minsep':>6} {'fail':>4} {'speedup':>7}"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        s = r["solve_ms"]
        sp = r.get("speedup_vs_baseline")
        print(
            f"{r['N']:>3} {r['neighbours']:>4} {r['solver']:>6} | {s['min']:6.3f} {s['median']:7.3f} "
            f"{s['p90']:6.3f} {s['p99']:6.3f} {s['max']:6.2f}    | {r['tracking_rmse_m']:6.3f} "
            f"{r['formation_rmse_m']:6.3f} {r['min_separation_m']:6.3f} {r['failures']:>4} "
            f"{'' if sp is None else f'{sp:6.1f}x':>7}"
        )
    print(f"(metres; d_min = {rows[0]['d_min_m']} m)")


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
