"""Fast sampling configurations of the diffusion residual and their forecast quality against the full sampler.

A configuration is ``{"steps": DDIM steps, "samples": S, "resample_every": R}`` (``DiffusionResidual.
set_sampling``); the full sampler is the shipped default (DDIM 5 steps, S = 8, R = 1). ``forecast_quality``
scores a configuration on held-out windows (B, H, 15) / (B, T, 6) / (B, T, 3) fed as ``streams`` parallel
agents that each walk a contiguous block of the windows one tick per call, so reuse (R > 1) sees the
consecutive ticks it would see in flight; every window is forecast exactly once.
"""

from __future__ import annotations

import numpy as np

from swarmrt.residual.data import rmse
from swarmrt.residual.learned import ResidualWindows

FULL = {"steps": 5, "samples": 8, "resample_every": 1}
CONFIGS: dict[str, dict[str, int]] = {  # bench row name -> sampling
    "dm": FULL,
    "dm-d5s4": {"steps": 5, "samples": 4, "resample_every": 1},
    "dm-d2s4": {"steps": 2, "samples": 4, "resample_every": 1},
    "dm-d2s2": {"steps": 2, "samples": 2, "resample_every": 1},
    "dm-d1s4": {"steps": 1, "samples": 4, "resample_every": 1},
    "dm-d1s2": {"steps": 1, "samples": 2, "resample_every": 1},
    "dm-d1s2-r2": {"steps": 1, "samples": 2, "resample_every": 2},
    "dm-d5s8-r4": {"steps": 5, "samples": 8, "resample_every": 4},
    "dm-d2s4-r2": {"steps": 2, "samples": 4, "resample_every": 2},
    "dm-d2s2-r2": {"steps": 2, "samples": 2, "resample_every": 2},
    "dm-d2s2-r4": {"steps": 2, "samples": 2, "resample_every": 4},
}


def stream_forecasts(model, w: ResidualWindows, streams: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """mean, std (len(w), T, 3) [N]: window j forecast by stream j // ceil(len / streams) at its turn."""
    n = len(w)
    block = -(-n // streams)
    mean, std = np.zeros(w.target.shape), np.zeros(w.target.shape)
    for i in range(block):
        idx = np.arange(streams) * block + i
        idx = idx[idx < n]
        m, s = model.forecast(w.hist[idx], w.plan[idx])
        mean[idx], std[idx] = m, s
    return mean, std


def forecast_quality(model, w: ResidualWindows, configs: dict[str, dict], streams: int = 64, seed: int = 0):
    """{name: {"horizon", "one_step": force RMSE [N] vs the truth, "vs_full": RMSE [N] of the mean vs the full
    sampler's mean, "horizon_rel_pct": (horizon - full horizon) / full horizon [%], "std_mean": mean spread
    [N]}} for each sampling in ``configs`` (the generator reseeded to ``seed`` for each)."""
    out, ref = {}, None
    for name, cfg in {"full": FULL, **configs}.items():
        model.set_sampling(**cfg)
        model.generator.manual_seed(seed)
        mean, std = stream_forecasts(model, w, streams)
        ref = mean if ref is None else ref
        out[name] = {
            **cfg,
            "horizon": rmse(mean, w.target)["rmse"],
            "one_step": rmse(mean[:, :1], w.target[:, :1])["rmse"],
            "vs_full": rmse(mean, ref)["rmse"],
            "std_mean": float(np.mean(np.linalg.norm(std, axis=-1))),
        }
    for r in out.values():
        r["horizon_rel_pct"] = 100.0 * (r["horizon"] / out["full"]["horizon"] - 1.0)
        r["one_step_rel_pct"] = 100.0 * (r["one_step"] / out["full"]["one_step"] - 1.0)
    model.set_sampling(**FULL)
    return out


def profile_net(model, rows: tuple[int, ...] = (1, 8, 70, 140, 280, 560), calls: int = 20) -> dict:
    """Where the sampling time goes: median ms of one traced U-Net call (x (n, T, 3)) per row count n, and the
    top operators of ``torch.profiler`` at the largest n. -> {"net_ms": {n: ms}, "ops": [(name, self %)]}."""
    import time

    import torch
    from torch.profiler import profile

    out: dict = {"net_ms": {}}
    with torch.inference_mode():
        for n in rows:
            net = model._traced_net(n)
            x, k, ce = torch.zeros(n, model.horizon, 3), torch.zeros(n, dtype=torch.long), torch.zeros(n, 16)
            ts = []
            for i in range(calls + 3):
                tic = time.perf_counter()
                net(x, k, cond_e=ce)
                if i >= 3:  # 3 warm-up calls
                    ts.append(1e3 * (time.perf_counter() - tic))
            out["net_ms"][n] = float(np.median(ts))
        with profile() as prof:
            for _ in range(5):
                model.diff.net(x, k, cond_e=ce)
    ev = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in ev) or 1.0
    top = sorted(ev, key=lambda e: -e.self_cpu_time_total)[:6]
    out["ops"] = [(e.key, round(100.0 * e.self_cpu_time_total / total, 1)) for e in top]
    return out
