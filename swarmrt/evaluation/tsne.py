"""``swarmrt eval tsne``: t-SNE of the true against the estimated residuals, per method (paper Fig. 7).

Protocol. Windows of the dataset's test split (``--data``, all scenarios, :func:`swarmrt.residual.data.
windows_from_dataset` with each model's H and T; the true Delta_{t..t+T-1} is the simulator's). ``--points``
windows are drawn at random, the same ones for every method (``--seeds`` subsets, seeds 0..K-1, give the mean ±
std of the numbers; the figure shows subset 0); each method's forecast mean (T, 3) and
the truth are flattened to 3T-vectors, z-scored with the truth's per-feature statistics, and all embedded
together by one scikit-learn ``TSNE`` (perplexity 30, PCA init, random_state 0), so the panels share axes.
Beside the picture, numbers: the force RMSE [N] over the windows, and the energy distance between the
estimated and the true 3T-dimensional distributions (0 = the same distribution; a mean-only model that
collapses the spread scores badly here even with a low RMSE). For ``dm`` a second panel, ``dm-sample``, shows one
diffusion sample per window instead of the mean of S: what the generative model draws.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from swarmrt.evaluation.common import (
    METHODS,
    add_html_argument,
    check_methods,
    fmt,
    mean_std,
    method_tree,
    parse_methods,
    save_outputs,
)


def energy_distance(x: np.ndarray, y: np.ndarray) -> float:
    """Energy distance between samples x (n, d) and y (m, d): 2 E|x-y| - E|x-x'| - E|y-y'| (>= 0)."""

    def mean_dist(a, b):
        return float(np.mean(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)))

    return 2.0 * mean_dist(x, y) - mean_dist(x, x) - mean_dist(y, y)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 4 min on the 2-core machine with the defaults (10 subsets x 500 windows x 4 models, "
        "then one t-SNE; measured 2026-12-15 under load: 229 s on a 1,200-frame dataset, whose test split "
        "already has more than 500 windows). Progress bar with ETA on stderr when it is a terminal."
    )
    p.add_argument("--data", type=Path, required=True, help="dataset folder (its test split is used)")
    p.add_argument("--methods", default="gp,dnn,gpt,dm", help="comma list (default gp,dnn,gpt,dm)")
    p.add_argument("--ckpt-dir", type=Path, default=None, help="folder with <model>.pt (default: shipped)")
    p.add_argument("--points", type=int, default=500, help="windows per method (default 500)")
    p.add_argument("--seeds", type=int, default=10, help="random window subsets for mean ± std (default 10)")
    p.add_argument("--json", type=Path, default=None, help="write the numbers (and the embedding) as JSON")
    p.add_argument("--png", type=Path, default=None, help="figure path (default: next to --json)")
    add_html_argument(p)


def run(args: argparse.Namespace) -> int:
    from sklearn.manifold import TSNE

    from swarmrt.residual import make_residual
    from swarmrt.residual.data import windows_from_dataset

    methods = [m for m in parse_methods(args.methods) if METHODS.get(m) != "zero"]
    check_methods(methods, args.ckpt_dir)
    models = {
        m: make_residual(METHODS[m], method_tree(m, args.ckpt_dir)["agent"].get("residual_ckpt"), horizon=8)
        for m in methods
    }
    H = max(m.history for m in models.values())
    T = min(m.horizon for m in models.values())
    w = windows_from_dataset(args.data, H, T, split="test")
    if not len(w):
        raise SystemExit(f"{args.data}: no test windows")
    runs = [(name, model, None) for name, model in models.items()]
    if "dm" in models:  # a generative model is also shown as what it generates: one sample per window
        runs.append(("dm-sample", models["dm"], 1))
    from tqdm import tqdm

    seeds = tqdm(range(args.seeds), desc="eval tsne", unit="subset", file=sys.stderr, disable=None)
    trials = [_score(runs, w, T, args.points, seed) for seed in seeds]
    rows = [
        {
            "method": name,
            "force_rmse_n": mean_std([t[0][name]["force_rmse_n"] for t in trials]),
            "energy_distance": mean_std([t[0][name]["energy_distance"] for t in trials]),
        }
        for name, _, _ in runs
    ]
    z = trials[0][1]  # the figure: the seed-0 subset
    n = len(z["true"])
    print(f"t-SNE of {n} test windows x {T} ticks", file=sys.stderr)
    emb = TSNE(n_components=2, perplexity=30, init="pca", random_state=0).fit_transform(
        np.vstack(list(z.values()))
    )
    parts = dict(zip(z, np.split(emb, len(z)), strict=True))
    print(f"\n  ({args.seeds} random subsets of {n} windows; mean ± std)")
    print(f"  {'method':<10} {'force RMSE [N]':>18} {'energy distance to true':>24}")
    for r in rows:
        print(f"  {r['method']:<10} {fmt(r['force_rmse_n']):>18} {fmt(r['energy_distance']):>24}")
    payload = {"rows": rows, "windows": n, "seeds": args.seeds, "horizon": T,
               "embedding": {k: v.tolist() for k, v in parts.items()}, "protocol": __doc__.strip()}  # fmt: skip
    save_outputs(args, "tsne", plot, parts, payload)
    return 0


def _score(runs, w, T: int, points: int, seed: int) -> tuple[dict, dict]:
    """One random subset of ``points`` windows: per method force RMSE and energy distance, and the z-scored
    3T-vectors ({"true": (n, 3T), method: (n, 3T)})."""
    from swarmrt.residual.data import rmse

    idx = np.sort(np.random.default_rng(seed).choice(len(w), min(points, len(w)), replace=False))
    w = w.subset(idx)
    truth = w.target.reshape(len(w), -1)
    mu, sd = truth.mean(0), truth.std(0) + 1e-9
    z, scores = {"true": (truth - mu) / sd}, {}
    for name, model, samples in runs:
        before = model.samples if samples is not None else None
        if samples is not None:
            model.set_sampling(samples=samples)
        try:
            mean, _ = model.forecast(w.hist[:, w.hist.shape[1] - model.history :], w.plan[:, : model.horizon])
        finally:
            if before is not None:
                model.set_sampling(samples=before)
        mean = mean[:, :T]
        z[name] = (mean.reshape(len(w), -1) - mu) / sd
        scores[name] = {
            "force_rmse_n": rmse(mean, w.target)["rmse"],
            "energy_distance": energy_distance(z[name], z["true"]),
        }
    return scores, z


def plot(parts: dict[str, np.ndarray], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarmrt.plots import save_figure

    names = [k for k in parts if k != "true"]
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.2), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        ax.scatter(*parts["true"].T, s=4, c="tab:red", alpha=0.5, label="true Δ")
        ax.scatter(*parts[name].T, s=4, c="tab:blue", alpha=0.5, label=f"{name} Δ̂")
        ax.set_title(name)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("swarmrt eval tsne (Fig. 7): true (red) vs estimated (blue) residual sequences")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
