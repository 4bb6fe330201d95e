"""Why does the diffusion refinement not help? Short, measured ablations of the refiner (issue 15, item 1).

Each variant trains a fresh refiner (``RefinerConfig`` + overrides) on the train split's present agents for
``--steps`` Adam steps and, every ``--eval-every`` steps, scores on the val (or test) split's agents, S = 20
samples, with the configured sampler: ADE/FDE of coarse + the sample mean, best-of-20 minADE/minFDE, the coverage
of the 20-sample range and error / spread (``swarmrt.predictor.calibration``), and the training loss (EMA). The
variant ``regress`` is a deterministic upper bound on what the conditioning can tell about the residual: the same
U-Net, its noisy input zeroed and k = 0, trained with MSE on the normalised residual (no diffusion).

``python -m swarmrt.predictor.refine_diag --predictor CKPT --data DIR --variant NAME[:key=value,...] ...
--steps N --eval-every M --json OUT``; one JSON row per (variant, step).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from swarmrt.config import parse_overrides
from swarmrt.predictor.calibration import Calibration
from swarmrt.predictor.refine import Refiner, RefinerConfig, _agents, training_batches


def _score(ref: Refiner, past, coarse, fut, S: int, regress: bool) -> dict:
    """Present agents' past (N, 8, 3), coarse, fut (N, 12, 3) [m] -> the metrics of one evaluation."""
    t0 = time.perf_counter()
    if regress:
        cond, local = ref.features(past, coarse)
        with torch.inference_mode():
            z = ref.diff.net(
                torch.zeros_like(local), torch.zeros(len(local), dtype=torch.long), cond=cond, local=local
            )
        corr = (z.double().numpy() * ref.res_std * ref.scale)[:, None]
    else:
        corr = ref.draw(past, coarse, S, torch.Generator().manual_seed(1))
    pred = coarse[:, None] + corr  # (N, S, 12, 3)
    d = np.linalg.norm(pred - fut[:, None], axis=-1)  # (N, S, 12)
    dm = np.linalg.norm(pred.mean(1) - fut, axis=-1)
    out = {
        "ade_mean": float(dm.mean()),
        "fde_mean": float(dm[:, -1].mean()),
        "min_ade": float(d.mean(-1).min(1).mean()),
        "min_fde": float(d[..., -1].min(1).mean()),
        "sample_s": time.perf_counter() - t0,
    }
    if pred.shape[1] > 1:
        cal = Calibration()
        cal.add(pred, fut)
        c = cal.summary()
        out.update(
            coverage=c["coverage_mean"], err_over_spread=c["error_over_spread"], spread_m=c["spread_mean_m"]
        )
    return out


def run_variant(predictor, data: dict, name: str, over: dict, steps: int, every: int, split: str, S: int):
    """-> list of rows {variant, step, loss, ...metrics}; ``data`` = {split: (past, coarse, fut)}."""
    regress = name.split(":")[0] == "regress"
    cfg = RefinerConfig.from_dict({**over, "steps": steps})
    ref = Refiner(predictor, cfg)
    past, coarse, fut = data["train"]
    d = (fut - coarse) / ref.scale
    ref.res_std = np.maximum(d.reshape(-1, 3).std(0), 1e-6)
    batch_of = training_batches(ref, past, coarse, fut)
    opt = torch.optim.Adam(ref.diff.parameters(), lr=cfg.lr)
    g = torch.Generator().manual_seed(cfg.seed)
    rows, ema, t0 = [], None, time.perf_counter()
    for step in range(1, steps + 1):
        ref.diff.train()
        x0, cond, local = batch_of(g)
        if regress:
            zero = torch.zeros(cfg.batch, dtype=torch.long)
            loss = torch.mean((ref.diff.net(torch.zeros_like(x0), zero, cond=cond, local=local) - x0) ** 2)
        else:
            loss = ref.diff.loss(x0, cond, local, generator=g)
        opt.zero_grad()
        loss.backward()
        opt.step()
        ema = float(loss.detach()) if ema is None else 0.98 * ema + 0.02 * float(loss.detach())
        if step % every == 0 or step == steps:
            ref.diff.eval()
            row = {"variant": name, "step": step, "loss_ema": ema, "train_s": time.perf_counter() - t0}
            row.update(_score(ref, *data[split], S, regress))
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def sweep_steps(
    ref: Refiner, data: tuple, steps: list[int], S: int, agents: int = 70, ddpm: bool = True, calls: int = 20
) -> list[dict]:
    """A trained refiner, eval agents (past, coarse, fut) -> per sampler setting (DDIM with each of ``steps``,
    then DDPM) the metrics of :func:`_score` and the median latency [ms] of ``predict_samples`` on one
    ``agents``-agent scene with S samples (``swarmrt.predictor.timing.measure``, 20 calls)."""
    from swarmrt.predictor.timing import measure

    rows = []
    for k in [*steps, None] if ddpm else steps:
        ref.sampler = "ddim" if k else "ddpm"
        if k:
            ref.cfg.ddim_steps = k
        row = {"variant": f"ddim-{k}" if k else "ddpm", **_score(ref, *data, S, False)}
        if calls:
            row["latency_ms"] = measure(ref, agents, calls, samples=S)["median"]
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def latency_grid(predictor, widths: list[int], steps: list[int], S: int, agents: int = 70, calls: int = 20):
    """Median ``predict_samples`` latency [ms] (one ``agents``-agent scene, S samples, DDIM) of freshly built
    refiners (latency does not depend on the weights) per (width, steps), and of the coarse predictor alone."""
    from swarmrt.predictor.timing import measure

    rows = [{"variant": "coarse", "latency_ms": measure(predictor, agents, calls)["median"]}]
    print(json.dumps(rows[0]), flush=True)
    for w in widths:
        for k in steps:
            ref = Refiner(predictor, RefinerConfig(width=w, ddim_steps=k))
            n = sum(p.numel() for p in ref.diff.parameters())
            row = {"variant": f"width-{w}/ddim-{k}", "params": n}
            row["latency_ms"] = measure(ref, agents, calls, samples=S)["median"]
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    from swarmrt.predictor.model import load_checkpoint
    from swarmrt.predictor.windows import windows_from_dataset

    ap = argparse.ArgumentParser(
        prog="python -m swarmrt.predictor.refine_diag", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--predictor", required=True, type=Path)
    ap.add_argument("--data", required=True, type=Path)
    ap.add_argument(
        "--variant", action="append", default=[], help="NAME[:key=value,...]; regress: upper bound"
    )
    ap.add_argument(
        "--refiner", type=Path, default=None, help="sweep the sampler steps of this trained refiner"
    )
    ap.add_argument("--ddim-steps", default="1,2,3,5,10,20", help="with --refiner: DDIM step counts")
    ap.add_argument("--latency-widths", default="", help="e.g. 32,16,8: latency grid of fresh refiners")
    ap.add_argument("--no-ddpm", action="store_true", help="with --refiner: DDIM rows only")
    ap.add_argument("--latency-calls", type=int, default=20, help="with --refiner: timed calls (0: none)")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--eval-every", type=int, default=500)
    ap.add_argument("--split", default="val", choices=("val", "test"))
    ap.add_argument(
        "--eval-agents", type=int, default=1500, help="evaluate on the first N agents of the split"
    )
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    predictor, _ = load_checkpoint(a.predictor)
    if a.latency_widths:
        widths = [int(x) for x in a.latency_widths.split(",")]
        rows = latency_grid(predictor, widths, [int(x) for x in a.ddim_steps.split(",")], a.samples)
        if a.json:
            a.json.write_text(json.dumps({"argv": sys.argv[1:], "rows": rows}, indent=1))
        return 0
    splits = (a.split,) if a.refiner is not None else ("train", a.split)
    data = {s: _agents(windows_from_dataset(a.data, None, s), predictor) for s in splits}
    data[a.split] = tuple(x[: a.eval_agents] for x in data[a.split])
    p, c, f = data[a.split]
    dc = np.linalg.norm(c - f, axis=-1)
    rows = [{"variant": "coarse", "ade_mean": float(dc.mean()), "fde_mean": float(dc[:, -1].mean())}]
    print(json.dumps(rows[0]), flush=True)
    if a.refiner is not None:
        from swarmrt.predictor.refine import load_refiner

        steps = [int(x) for x in a.ddim_steps.split(",")]
        ref = load_refiner(a.refiner)
        rows += sweep_steps(ref, data[a.split], steps, a.samples, ddpm=not a.no_ddpm, calls=a.latency_calls)
    for spec in a.variant:
        name, _, kv = spec.partition(":")
        over = dict(parse_overrides([x for x in kv.split(",") if x])) if kv else {}
        rows += run_variant(predictor, data, spec, over, a.steps, a.eval_every, a.split, a.samples)
    if a.json:
        a.json.write_text(json.dumps({"argv": sys.argv[1:], "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
