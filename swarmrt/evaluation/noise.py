"""``swarmrt eval noise``: inter-UAV distance convergence under Gaussian and under Cauchy (heavy-tailed)
disturbances, each model trained on 10 s of 20 Hz data (paper Fig. 5).

Protocol, per disturbance kind (``gaussian``: force noise std 0.3 N per axis; ``cauchy``: Cauchy scale 0.3 N
clipped at 3 N; both on top of 5 % mass error, drag k 0.1, wind 1 m/s with 0.5 m/s OU gusts and downwash):

1. Training data: ``--train-s`` (default 10) s at 20 Hz of the nominal DNMPC flying the 3-UAV triangle
   (d_ref 1.2 m) on a 3 m/s circle (radius 8 m), seed 0, in-process; windows of every UAV
   (:func:`swarmrt.residual.data.windows_from_arrays`).
2. Every learned method is trained on those windows only (the quick budgets in ``QUICK``), into
   ``--work DIR/<kind>/<model>.pt``.
3. Trials: the same circle, seeds 1000 + s, start positions jittered by 0.4 m (``sim.x0_jitter``), so the
   pair distances have to converge to d_ref; ``--duration`` s each.

Metrics per trial: ``converged_rmse_m``, the RMS of ``|C_ij|`` over the second half of the run; ``peak_err_m``,
max ``|C_ij|`` after 3 s; ``osc_std_m``, the std of the pair distances over the second half (oscillation).
The figure plots the mean (over trials and pairs) distance error ``C_ij(t)`` per method, one panel per kind.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from swarmrt.evaluation.common import (
    EVAL_SEED0,
    METHODS,
    Case,
    add_common_arguments,
    case_tree,
    fmt,
    group,
    parse_methods,
    run_cases,
    save_outputs,
)
from swarmrt.evaluation.control import DEFAULT_METHODS
from swarmrt.residual import NO_CHECKPOINT, base_model

KINDS = ("gaussian", "cauchy")
QUICK = {  # training budgets for 10 s of data (fields absent from a model's Config are ignored)
    "gp": {},
    "dnn": {"epochs": 300},
    "gpt": {"epochs": 150},
    "diffusion": {"steps": 1500, "batch": 128, "val_every": 1500},
}


def disturbances(kind: str) -> dict:
    noise = {"std": [0.3, 0.3, 0.3], "distribution": kind}
    if kind == "cauchy":
        noise["clip"] = 3.0
    return {
        "mass": {"mass_error": 0.05},
        "drag": {"k": 0.1},
        "wind": {"mean": [1.0, 0.0, 0.0], "sigma": [0.5, 0.5, 0.2], "tau": 2.0},
        "noise": noise,
        "downwash": {"enabled": True},
    }


def base_tree(kind: str, seed: int, duration: float, jitter: float) -> dict:
    return {
        "swarm": f"noise-{kind}",
        "duration_s": duration,
        "seed": seed,
        "scenario": {
            "name": "triangle-circle",
            "params": {"d_ref": 1.2, "speed": 3.0, "radius": 8.0, "altitude": 2.0, "duration": duration},
        },
        "sim": {"disturbances": disturbances(kind), "x0_jitter": jitter},
    }


def train_models(kind: str, methods: list[str], train_s: float, work: Path) -> Path:
    """Fly the training run, train each learned method on it; returns the folder of ``<model>.pt``."""
    from swarmrt.config import RunConfig
    from swarmrt.residual import residual_class
    from swarmrt.residual.data import windows_from_arrays
    from swarmrt.residual.learned import save_residual
    from swarmrt.run.inprocess import run_inprocess

    out = work / kind
    out.mkdir(parents=True, exist_ok=True)
    if all(METHODS[m] in NO_CHECKPOINT for m in methods):
        return out
    cfg = RunConfig.model_validate(base_tree(kind, 0, train_s, 0.0))
    rec = run_inprocess(cfg)
    for m in methods:
        name = METHODS[m]
        if name in NO_CHECKPOINT:
            continue
        cls = residual_class(name)
        fields = set(cls.Config.model_fields)
        c = cls.Config(**{k: v for k, v in QUICK[name].items() if k in fields})
        w = windows_from_arrays(rec.pos, rec.vel, rec.force, rec.residual, cfg.nmpc.dt, cfg.nmpc.mass,
                                cfg.nmpc.g0, c.history, c.horizon, source=f"noise-{kind}")  # fmt: skip
        print(f"eval noise: training {name} on {len(w)} windows ({train_s:g} s, {kind})", file=sys.stderr)
        model = cls(c)
        metrics = model.fit(w, None, progress=True)
        save_residual(out / f"{name}.pt", model, f"eval-noise-{kind}-{train_s:g}s", {"fit": metrics})
    return out


def reduce_trial(r: dict, dt: float) -> dict:
    d = np.asarray(r.pop("pair_dist_m"))  # (K, P)
    err = d - np.asarray(r["d_ref_m"])[None, :]
    half, k3 = d.shape[0] // 2, int(round(3.0 / dt))
    r["converged_rmse_m"] = float(np.sqrt(np.mean(err[half:] ** 2)))
    r["peak_err_m"] = float(np.max(np.abs(err[k3:])))
    r["osc_std_m"] = float(np.mean(np.std(d[half:], axis=0)))
    r["mean_err_trace"] = np.mean(np.abs(err), axis=1).tolist()
    return r


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 20-40 min on the 2-core machine with the defaults (2 noise kinds x 6 methods x 10 "
        "seeds x 20 s, --jobs 2, extrapolated from the per-method cost of eval control's 3 s trials under "
        "load; the models' training on 10 s of data comes on top and was not timed). Progress bar with ETA on"
        " stderr when it is a terminal."
    )
    add_common_arguments(p, duration=20.0, methods=DEFAULT_METHODS)
    p.add_argument("--train-s", type=float, default=10.0, help="seconds of 20 Hz training data (default 10)")
    p.add_argument("--work", type=Path, default=Path("runs/eval-noise"), help="where the models are trained")


def run(args: argparse.Namespace) -> int:
    methods = parse_methods(args.methods)
    bad = [m for m in methods if m not in METHODS or base_model(METHODS[m]) != METHODS[m]]
    if bad:  # the variants fly shipped checkpoints; this evaluation trains plain models on its own data
        raise SystemExit(
            f"--methods: unknown or not trainable here {bad} (choose from {', '.join(DEFAULT_METHODS)})"
        )
    cases = []
    for kind in KINDS:
        ckpt_dir = train_models(kind, methods, args.train_s, args.work)
        for m in methods:
            for s in range(args.seeds):
                tree = case_tree(base_tree(kind, EVAL_SEED0 + s, args.duration, 0.4), m, ckpt_dir)
                cases.append(Case({"method": m, "noise": kind, "seed": s}, tree, traces=True))
    results = [reduce_trial(r, 0.05) for r in run_cases(cases, args.jobs, "eval noise")]
    rows = group(
        results, ("noise", "method"), ("converged_rmse_m", "peak_err_m", "osc_std_m", "tracking_err_m")
    )
    print(
        f"\nFig. 5 ({args.seeds} trials x {args.duration:g} s; models trained on {args.train_s:g} s of 20 Hz data)"
    )
    print(
        f"  {'noise':<9} {'method':<7} {'converged |C| RMS [m]':>22} {'peak |C| [m]':>16} {'oscillation [m]':>18}"
    )
    for r in rows:
        print(f"  {r['noise']:<9} {r['method']:<7} {fmt(r['converged_rmse_m'], 4):>22} {fmt(r['peak_err_m']):>16} "
              f"{fmt(r['osc_std_m'], 4):>18}")  # fmt: skip
    save_outputs(args, "noise", plot, results, {"rows": rows, "trials": results, "protocol": __doc__.strip()})
    return 0


def plot(results: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarmrt.plots import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, kind in zip(axes, KINDS, strict=True):
        for m in dict.fromkeys(r["method"] for r in results):
            sel = [r for r in results if r["noise"] == kind and r["method"] == m]
            if not sel:
                continue
            tr = np.mean([r["mean_err_trace"] for r in sel], axis=0)
            ax.plot(np.asarray(sel[0]["t"]), tr, label=m, lw=1.2)
        ax.set(title=f"{kind} disturbances", xlabel="t [s]", ylabel="mean |d_ij - d_ref| [m]", yscale="log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("swarmrt eval noise (Fig. 5): inter-UAV distance convergence")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
