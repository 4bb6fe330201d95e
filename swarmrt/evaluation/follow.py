"""``swarmrt eval follow``: a formation follows a leader whose future it does not know (``agent.reference:
predicted``), with the NMPC reference built from the leader's predicted key points by each predictor.

Protocol. A 3-UAV triangle of side 3 m; UAV 0 is the leader and flies its own path (a DroneAgent tracking its
scenario reference, separation only, no formation terms); UAVs 1 and 2 observe the leader's track (the first
sample of each plan they receive, 20 Hz), predict its next 12 frames at 10 Hz with the reference predictor,
and fly the PCHIP curve through the last observation and the predicted frames 3/6/9/12, offset by their slot
(docs/PREDICTION.md, "In the loop"); the leader's plan itself is replaced by that predicted curve in their
NMPC (separation and formation terms), so nothing of the leader's future reaches them. ``oracle`` takes the key
points from the leader's true path (its scenario reference, which it tracks to ``leader_tracking_err_m``).
Leaders: ``wander`` = the ``triangle-wander`` path of seed 1000 + s (3 m/s mean, curvature 0.1 1/m, gentle
climbs); ``replay:<name>`` = a real recorded flight (:data:`swarmrt.scenarios.leader.REPLAYS`), rotated about
z by 36 s degrees in trial s. Default disturbances (the "moderate" preset, seed 1000 + s), ideal links, lockstep
in-process (:func:`swarmrt.run.inprocess.run_inprocess`). Metrics after ``SKIP_S`` (the predictors' 0.7 s
of history and the start transient):

* ``tracking_err_m``: RMS over ticks and followers of ``||p_i - (p_L + o_i - o_L)||``, p_L the leader's true
  (simulated, not the sensor model's) position at the same tick, o the layout's slot offsets: the follower against where its slot
  truly is;
* ``formation_rmse_m``: RMS of ``C_ij = ||p_i - p_j|| - d_ref`` over the three pairs (paper eq. 1);
* ``reference_err_m``: RMS of the follower's reference at k = 0 against its true slot (the prediction's error
  where it is used most); ``leader_tracking_err_m``, ``min_separation_m``.

Mean ± std over the trials. Target (issue 15): the ``ours`` reference cuts ``tracking_err_m`` by >= 20 %
versus ``cv`` on every leader (``targets`` in the JSON, measured, never tuned).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from swarmrt.evaluation.common import EVAL_SEED0, add_html_argument, fmt, group, grouped_bars, save_outputs
from swarmrt.predictor.neighbour import REFERENCE_PREDICTORS

SKIP_S = 2.0
D_REF = 3.0
LEADERS = ("wander", "replay:uzh-fpv-5", "replay:crazyflie-spiral")
METRICS = (
    "tracking_err_m",
    "formation_rmse_m",
    "reference_err_m",
    "leader_tracking_err_m",
    "min_separation_m",
)
TARGET = 0.20  # ours cuts the tracking error by at least this fraction versus cv


def scenario_tree(leader: str, trial: int, duration: float) -> tuple[dict[str, Any], float]:
    """The scenario section for ``leader`` in trial ``trial`` and the run's duration [s] (a replay's length at
    most)."""
    if leader == "wander":
        return {"name": "triangle-wander", "params": {"d_ref": D_REF, "seed": EVAL_SEED0 + trial,
                                                      "duration": duration}}, duration  # fmt: skip
    from swarmrt.scenarios.leader import REPLAY_NAMES, Replay

    name = leader.removeprefix("replay:")
    if not leader.startswith("replay:") or name not in REPLAY_NAMES:
        raise SystemExit(
            f"--leaders: unknown leader {leader!r} (wander, or replay:<{'|'.join(REPLAY_NAMES)}>)"
        )
    params = {"recording": REPLAY_NAMES.index(name), "d_ref": D_REF, "yaw_deg": 36.0 * trial}
    return {"name": "triangle-replay", "params": params}, min(duration, Replay(name).duration)


def case(leader: str, reference: str, trial: int, duration: float) -> dict[str, Any]:
    scenario, dur = scenario_tree(leader, trial, duration)
    tree = {
        "swarm": "follow",
        "duration_s": dur,
        "seed": EVAL_SEED0 + trial,
        "scenario": scenario,
        "agent": {"reference": "predicted", "reference_predictor": reference, "leader": 0},
    }
    return {"leader": leader, "reference": reference, "seed": trial, "tree": tree}


def run_one(c: dict[str, Any]) -> dict[str, Any]:
    """Worker: fly one case in-process and reduce it to the metrics of the module docstring."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "torch" in sys.modules or c["reference"] in ("tcn", "ours", "ours-ddim"):
        import torch

        torch.set_num_threads(1)
    from swarmrt.config import RunConfig
    from swarmrt.metrics import constrained_pairs, formation_rmse, pair_distances
    from swarmrt.run.inprocess import run_inprocess

    cfg = RunConfig.model_validate(c["tree"])
    rec = run_inprocess(cfg)
    k0 = int(round(SKIP_S / cfg.nmpc.dt))
    lead = cfg.agent.leader
    ref = rec.agents[0].scenario.reference
    fol = [i for i in range(ref.n_uav) if i != lead]
    pos = rec.pos if rec.true_pos is None else rec.true_pos  # (K, M, 3) the truth, not the sensor model's
    slot = pos[:, lead : lead + 1] + (ref.offsets[fol] - ref.offsets[lead])[None]  # (K, F, 3)

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum(x[k0:] ** 2, axis=-1))))

    d_ref = rec.agents[0].d_ref
    return {
        **{k: c[k] for k in ("leader", "reference", "seed")},
        "tracking_err_m": rms(pos[:, fol] - slot),
        "formation_rmse_m": float(formation_rmse(pos, constrained_pairs(d_ref), d_ref, skip=k0)),
        "reference_err_m": rms(rec.ref[:, fol] - slot),
        "leader_tracking_err_m": rms(pos[:, lead] - ref.ref(lead, rec.t)[:, :3]),
        "min_separation_m": float(np.min(pair_distances(pos)[0])),
        "fallback_ticks": int(np.sum(rec.status != "ok")),
        "duration_s": cfg.duration_s,
    }


def run_all(cases: list[dict[str, Any]], jobs: int) -> list[dict[str, Any]]:
    """Every case (spawned workers when jobs > 1) behind a progress bar; results in case order."""
    from tqdm import tqdm

    bar = {"total": len(cases), "desc": "eval follow", "unit": "run", "file": sys.stderr, "disable": None}
    if jobs <= 1:
        return [run_one(c) for c in tqdm(cases, **bar)]
    with multiprocessing.get_context("spawn").Pool(jobs) as pool:  # never fork a process that holds torch
        return list(tqdm(pool.imap(run_one, cases), **bar))


def targets(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per leader: ours against cv on the mean tracking error, reduction = 1 - ours / cv, met if >= TARGET."""
    out = []
    for leader in dict.fromkeys(r["leader"] for r in rows):
        by = {r["reference"]: r["tracking_err_m"]["mean"] for r in rows if r["leader"] == leader}
        if "cv" in by and "ours" in by:
            red = 1.0 - by["ours"] / by["cv"]
            out.append({"leader": leader, "cv_m": by["cv"], "ours_m": by["ours"], "reduction": red,
                        "target": TARGET, "met": bool(red >= TARGET)})  # fmt: skip
    return out


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarmrt.plots import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    bars = [{**r, "method": r["reference"]} for r in rows]
    for ax, metric, label in zip(axes, ("tracking_err_m", "formation_rmse_m"),
                                 ("tracking error vs the true slot [m]", "formation RMSE [m]"), strict=True):  # fmt: skip
        grouped_bars(ax, bars, lambda r: r["leader"], metric)
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8)
    fig.suptitle("swarmrt eval follow: references from the leader's predicted key points, mean ± std")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration with the defaults (3 leaders x 6 references x 10 seeds, 30 s runs, the UZH-FPV replay 19.2 s): "
        "about 46 min at --jobs 1 on the 2-core machine shared with other jobs (2026-12-21: wander 19, uzh-fpv-5 16, "
        "crazyflie-spiral 11 min; ours-ddim is half of it). Progress bar with ETA on stderr when it is a "
        "terminal. --quick: 2 seeds, 6 s (tests)."
    )
    p.add_argument("--seeds", type=int, default=None, help="trials per leader and reference (default 10)")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds per trial (default 30)")
    p.add_argument("--leaders", default=",".join(LEADERS), help=f"comma list (default {','.join(LEADERS)})")
    p.add_argument("--references", default=",".join(REFERENCE_PREDICTORS),
                   help=f"comma list from {','.join(REFERENCE_PREDICTORS)} (default all)")  # fmt: skip
    p.add_argument("--quick", action="store_true", help="2 seeds x 6 s (unless given): a smoke run")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes (max 2)")
    p.add_argument("--json", type=Path, default=None, help="write the results as JSON")
    p.add_argument("--png", type=Path, default=None, help="the figure (default: next to --json, or skip)")
    p.add_argument("--merge", type=Path, nargs="+", default=None, metavar="F",
                   help="fly nothing: tabulate the runs of earlier --json outputs (e.g. one per leader)")  # fmt: skip
    add_html_argument(p)


def run(args: argparse.Namespace) -> int:
    seeds = args.seeds or (2 if args.quick else 10)
    duration = args.duration or (6.0 if args.quick else 30.0)
    leaders = [x.strip() for x in args.leaders.split(",") if x.strip()]
    refs = [x.strip() for x in args.references.split(",") if x.strip()]
    for r in refs:
        if r not in REFERENCE_PREDICTORS:
            raise SystemExit(f"--references: unknown {r!r} (choose from {', '.join(REFERENCE_PREDICTORS)})")
    if args.merge:
        import json

        results = [r for f in args.merge for r in json.loads(Path(f).read_text())["runs"]]
        seeds = len({r["seed"] for r in results})
    else:
        cases = [case(ld, r, s, duration) for ld in leaders for r in refs for s in range(seeds)]
        results = run_all(cases, args.jobs)
    rows = group(results, ("leader", "reference"), METRICS)
    for row in rows:
        row["trials"] = row["tracking_err_m"]["n"]
    tgt = targets(rows)
    print(f"\nFollowing a leader ({seeds} trials; mean ± std [m])")
    print(f"  {'leader':<24} {'reference':<10} {'tracking err':>16} {'formation RMSE':>16} {'ref err':>8}")
    for r in rows:
        print(f"  {r['leader']:<24} {r['reference']:<10} {fmt(r['tracking_err_m'], 4):>16} "
              f"{fmt(r['formation_rmse_m'], 4):>16} {r['reference_err_m']['mean']:>8.4f}")  # fmt: skip
    for t in tgt:
        print(f"  target {t['leader']}: ours {t['ours_m']:.4f} vs cv {t['cv_m']:.4f} m = "
              f"{100 * t['reduction']:.0f} % lower ({'met' if t['met'] else 'missed'}, target 20 %)")  # fmt: skip
    payload = {"rows": rows, "targets": tgt, "runs": results, "protocol": __doc__.strip(),
               "settings": {"seeds": seeds, "duration_s": sorted({r["duration_s"] for r in results}), "skip_s": SKIP_S, "d_ref_m": D_REF}}  # fmt: skip
    save_outputs(args, "follow", plot, rows, payload)
    return 0
