"""The minibatch training loop the torch residual baselines (dnn, gpt) share: Adam(W) on an MSE in normalised
units, a tqdm bar, validation force RMSE [N] every ``eval_every`` steps, best-validation weights kept."""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from swarmrt.residual.learned import ResidualWindows


def fit_minibatch(
    model: Any,
    loss_fn: Callable[[Any], Any],
    n: int,
    opt: Any,
    steps: int,
    batch: int,
    eval_every: int,
    val: ResidualWindows | None,
    progress: bool,
    seed: int,
    clip_grad: float | None = None,
) -> dict:
    """Train ``model.net`` for ``steps`` minibatches of ``batch`` rows drawn without replacement from ``n``
    (``loss_fn(idx) -> scalar tensor``); returns {"steps", "fit_s", "val_curve"} and, with ``val``, "val"
    (the :func:`swarmrt.residual.data.rmse` of the kept weights). ``model.forecast`` must work mid-training."""
    import torch
    from tqdm import tqdm

    from swarmrt.residual.data import forecast_windows, rmse

    rng = np.random.default_rng(seed)
    wall = time.perf_counter()
    best, best_state, curve, step = np.inf, None, [], 0
    bar = tqdm(total=steps, desc=model.name, unit="step", disable=not progress)
    while step < steps:
        perm = torch.from_numpy(rng.permutation(n))
        for i in range(0, n, batch):
            model.net.train()
            loss = loss_fn(perm[i : i + batch])
            opt.zero_grad()
            loss.backward()
            if clip_grad is not None:
                torch.nn.utils.clip_grad_norm_(model.net.parameters(), clip_grad)
            opt.step()
            step += 1
            bar.update(1)
            if step % eval_every == 0 or step >= steps:
                has_val = val is not None and len(val)
                score = rmse(forecast_windows(model, val)[0], val.target)["rmse"] if has_val else -step
                curve.append(score)
                bar.set_postfix(loss=f"{loss.item():.4f}", val_rmse=f"{score:.4f}")
                if score < best:
                    best, best_state = score, copy.deepcopy(model.net.state_dict())
            if step >= steps:
                break
    bar.close()
    if best_state is not None:
        model.net.load_state_dict(best_state)
    model.net.eval()
    metrics: dict = {"steps": step, "fit_s": time.perf_counter() - wall, "val_curve": curve}
    if val is not None and len(val):
        metrics["val"] = rmse(forecast_windows(model, val)[0], val.target)
    return metrics
