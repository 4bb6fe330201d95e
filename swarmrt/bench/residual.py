"""``swarmrt bench residual``: latency of one residual estimate, for one agent and for 70 agents batched.

Protocol. Every model whose checkpoint is in ``--ckpt-dir`` (default: the shipped
``swarmrt/residual/checkpoints``), as the agent calls it: ``forecast(hist (B, H, 15), plan (B, T, 6))`` with
B = 1 and B = ``--agents`` (default 70), torch in eval + inference mode with ``--threads`` intra-op threads
(default 1, what each agent process uses; numpy's BLAS is limited to the same with threadpoolctl). Conditions are real windows of the dataset's test split with
``--data DIR`` or, without it, a hover history with small seeded noise. ``--repeats`` timed calls after 5
warm-up calls, taken in blocks of 10 from every row in turn (so the full sampler, the baseline, is measured
under the same machine load as every fast row); median, p90, p99 and mean of ``perf_counter`` per call. With ``--data`` successive calls are
successive ticks of the same flights (agent j walks the test windows from its own start), which the reuse
configurations need; a call that reuses costs almost nothing, so with R > 1 the mean (amortised) and p90/p99
(the sampling ticks) are the numbers to read, not the median. The diffusion model is timed with its default
sampler (DDIM 5 steps, S = 8; row ``dm``, the baseline), with each fast configuration of
:data:`swarmrt.residual.fastsample.CONFIGS` (rows ``dm-d<steps>s<S>[-r<R>]``) and with the DDPM sampler
(row ``dm-ddpm``). With ``--data`` the forecast quality of each fast configuration against the full sampler
is also measured on the first ``--quality-windows`` test windows (``quality`` in the JSON).

``--realtime``: also fly ``swarmrt run`` (3 UAVs, realtime clock at 20 Hz, the demo scenario and links,
DM-NMPC) for ``--realtime-s`` seconds as real processes and report the agents' whole tick (residual + NMPC +
messaging) and deadline-miss rate (tick wall time > 50 ms) from the run's metrics.json.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

import numpy as np

from swarmrt.bench import machine_info

JSON_NAMES = {"zero": "dnmpc", "gp": "gp", "dnn": "dnn", "gpt": "gpt", "diffusion": "dm"}
NO_CKPT_ROWS = (("dnmpc", "zero"), ("hold", "hold"), ("dob", "dob"), ("l1", "l1"))  # row name, model


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 11 min on the 2-core machine for docs/bench/residual.json (--repeats 60, 38 rows, "
        "the quality table on 3,000 windows; measured 2026-12-21 under a load average of 10, where the DDPM "
        "70-agent row alone took 4 min); the default 200 repeats take about 3x the timed part. --realtime "
        "adds the --realtime-s run and its start-up (about 30 s). Progress bar per round on stderr when it "
        "is a terminal."
    )
    p.add_argument("--agents", type=int, default=70, help="batch size of the batched row (default 70)")
    p.add_argument("--repeats", type=int, default=200, help="timed calls per row (default 200)")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1)")
    p.add_argument("--ckpt-dir", type=Path, default=None, help="folder with <model>.pt (default: shipped)")
    p.add_argument("--data", type=Path, default=None, help="dataset folder: condition on real test windows")
    p.add_argument(
        "--quality-windows",
        type=int,
        default=3000,
        help="with --data: test windows for the quality table (0: off)",
    )
    p.add_argument("--profile", action="store_true", help="also time one U-Net call by row count (profile)")
    p.add_argument("--realtime", action="store_true", help="also fly a realtime 3-UAV DM-NMPC run (20 Hz)")
    p.add_argument("--realtime-s", type=float, default=20.0, help="realtime run length [s] (default 20)")
    p.add_argument("--json", type=Path, default=None, help="write the rows as JSON")


@functools.lru_cache(maxsize=8)
def _test_windows(data: Path, history: int, horizon: int):
    """The dataset's test windows for (H, T), read once per benchmark run, not once per row."""
    from swarmrt.residual.data import windows_from_dataset

    return windows_from_dataset(data, history, horizon, split="test")


def conditions(model, b: int, data: Path | None, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """hist (b, H, 15), plan (b, T, 6): dataset test windows (cycled) or a noisy hover."""
    H, T = model.history, model.horizon
    if data is not None:
        w = _test_windows(Path(data), H, T)
        idx = np.arange(b) % len(w)
        return w.hist[idx], w.plan[idx]
    rng = np.random.default_rng(seed)
    hist = np.zeros((b, H, 15))
    hist[..., 2] = 2.0
    hist[..., 11] = 9.81
    hist += rng.normal(0.0, 0.05, hist.shape)
    plan = np.zeros((b, T, 6))
    plan[..., 2] = 2.0
    return hist, plan


def tick_conditions(model, b: int, data: Path | None):
    """Call i -> (hist (b, H, 15), plan (b, T, 6)) of b agents: with ``--data``, agent j at call i gets test
    window (s_j + i) mod len (s_j evenly spaced), so consecutive calls are consecutive ticks of one flight
    (what reuse needs) except where a flight ends; without data, the same noisy hover each call."""
    if data is None:
        fixed = conditions(model, b, None)
        return lambda i: fixed
    w = _test_windows(Path(data), model.history, model.horizon)
    starts = (np.arange(b) * len(w)) // b
    return lambda i: (w.hist[(starts + i) % len(w)], w.plan[(starts + i) % len(w)])


def measure_interleaved(jobs: list[tuple[object, int]], repeats: int, data: Path | None, block: int = 10):
    """Latency [ms] of each (model, b) job: 5 warm-up calls, then ``repeats`` successive-tick calls timed in
    blocks of ``block`` taken in turn from every job, so a change in machine load hits all rows alike.
    -> [{"median", "p90", "p99", "mean", "n"}] per job."""
    conds = [tick_conditions(m, b, data) for m, b in jobs]
    for (m, _), c in zip(jobs, conds, strict=True):
        for i in range(5):
            m.forecast(*c(i))
    from tqdm import tqdm

    ts = np.empty((len(jobs), repeats))
    blocks = tqdm(
        range(0, repeats, block), desc="bench residual", unit="round", file=sys.stderr, disable=None
    )
    for lo in blocks:
        for j, (m, _) in enumerate(jobs):
            for i in range(lo, min(lo + block, repeats)):
                hist, plan = conds[j](5 + i)
                tic = time.perf_counter()
                m.forecast(hist, plan)
                ts[j, i] = 1e3 * (time.perf_counter() - tic)
    out = []
    for t in ts:
        q = np.percentile(t, [50, 90, 99])
        out.append({"median": float(q[0]), "p90": float(q[1]), "p99": float(q[2]), "mean": float(t.mean())})
        out[-1]["n"] = repeats
    return out


def measure(model, b: int, repeats: int, data: Path | None) -> dict[str, float]:
    """Latency [ms] of one (model, b): :func:`measure_interleaved` with one job."""
    return measure_interleaved([(model, b)], repeats, data)[0]


def models(ckpt_dir: Path | None) -> list[tuple[str, object]]:
    from swarmrt.residual import CHECKPOINT_DIR, make_residual
    from swarmrt.residual.fastsample import CONFIGS

    root = ckpt_dir or CHECKPOINT_DIR
    out: list[tuple[str, object]] = [(n, make_residual(m, horizon=8)) for n, m in NO_CKPT_ROWS]
    for name in ("gp", "dnn", "gpt", "diffusion"):
        path = root / f"{name}.pt"
        if not path.is_file():
            print(f"bench residual: no {path}; skipping {name}", file=sys.stderr)
            continue
        if name != "diffusion":
            out.append((JSON_NAMES[name], make_residual(name, path)))
            continue
        for row, sampling in CONFIGS.items():  # the full sampler (row dm) and the fast configurations
            m = make_residual(name, path)
            m.set_sampling(**sampling)
            out.append((row, m))
        m2 = make_residual(name, path)
        m2.set_sampling(sampler="ddpm")
        out.append(("dm-ddpm", m2))
    return out


def quality(ckpt_dir: Path | None, data: Path, windows: int) -> dict:
    """Forecast quality of every fast configuration against the full sampler on the first ``windows`` test
    windows (:func:`swarmrt.residual.fastsample.forecast_quality`)."""
    from swarmrt.residual import CHECKPOINT_DIR, make_residual
    from swarmrt.residual.fastsample import CONFIGS, forecast_quality

    m = make_residual("diffusion", (ckpt_dir or CHECKPOINT_DIR) / "diffusion.pt")
    w = _test_windows(Path(data), m.history, m.horizon)
    w = w.subset(np.arange(min(windows, len(w))))
    q = forecast_quality(m, w, {k: v for k, v in CONFIGS.items() if k != "dm"})
    for name, r in q.items():
        print(
            f"  {name:<11} horizon RMSE {r['horizon']:.4f} N ({r['horizon_rel_pct']:+.1f} % vs full), one-step "
            f"{r['one_step']:.4f} N ({r['one_step_rel_pct']:+.1f} %), |mean - full| {r['vs_full']:.3f} N, "
            f"spread {r['std_mean']:.3f} N"
        )
    return {"windows": len(w), "configs": q}


def realtime_run(seconds: float, out: Path) -> dict:
    import json

    from swarmrt.config import load_config
    from swarmrt.run.launch import Launcher

    cfg = load_config(
        None, ["clock=realtime", f"duration_s={seconds}", "agent.residual=diffusion"], preset="demo"
    )
    launcher = Launcher(cfg, out, quiet=True)
    try:
        launcher.start()
        rc = launcher.wait()
    finally:
        launcher.stop()
    path = out / "metrics.json"
    if rc != 0 or not path.is_file():
        return {"error": f"realtime run failed (rc {rc}); logs in {out}"}
    m = json.loads(path.read_text())
    return {
        "run_dir": str(out),
        "uavs": 3,
        "rate_hz": 20,
        "deadline_miss_rate": m.get("deadline_miss_rate"),
        "per_uav_tick_ms": {k: v.get("tick_ms") for k, v in m.get("per_uav", {}).items()},
        "formation_rmse_m": m.get("formation_rmse_m"),
    }


def run(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(args.threads)
    rows = []
    try:  # numpy's BLAS (the GP) gets the same thread budget, or its idle workers spin against torch
        from threadpoolctl import threadpool_limits

        limits = threadpool_limits(args.threads)
    except ImportError:
        limits = None
    # one model instance per (row, agents): reuse state must not mix batch sizes
    jobs = [(name, model, b) for b in (1, args.agents) for name, model in models(args.ckpt_dir)]
    print(f"bench residual: {len(jobs)} rows interleaved, {args.repeats} calls each", file=sys.stderr)
    lats = measure_interleaved([(m, b) for _, m, b in jobs], args.repeats, args.data)
    for (name, _, b), lat in zip(jobs, lats, strict=True):
        rows.append({"method": name, "agents": b, "latency_ms": lat})
        print(
            f"  {name:<11} agents={b:<3} median {lat['median']:7.3f} ms   p90 {lat['p90']:7.3f} ms   "
            f"p99 {lat['p99']:7.3f} ms   mean {lat['mean']:7.3f} ms"
        )
    if limits is not None:
        limits.unregister()
    out = {
        "benchmark": "residual",
        "rows": rows,
        "threads": args.threads,
        "conditions": "dataset test windows" if args.data else "synthetic hover",
        "machine": machine_info(args.threads),
        "protocol": __doc__.strip(),
    }
    if args.profile:
        from swarmrt.residual import CHECKPOINT_DIR, make_residual
        from swarmrt.residual.fastsample import profile_net

        out["profile"] = profile_net(
            make_residual("diffusion", (args.ckpt_dir or CHECKPOINT_DIR) / "diffusion.pt")
        )
        print(f"  U-Net call [ms] by rows (samples x agents): {out['profile']['net_ms']}; eager ops at the "
              f"largest: {out['profile']['ops']}")  # fmt: skip
    if args.data is not None and args.quality_windows > 0:
        print("forecast quality on held-out test windows (fast configurations vs the full sampler):")
        out["quality"] = quality(args.ckpt_dir, args.data, args.quality_windows)
    if args.realtime:
        rt = realtime_run(
            args.realtime_s, Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-bench-residual-rt"
        )
        out["realtime"] = rt
        print(f"  realtime 3-UAV DM-NMPC at 20 Hz: {rt}")
    print(
        "(targets: dm one agent <= 3 ms, 70 agents <= 10 ms median, quality within 5 % of the full sampler)"
    )
    if args.json:
        from swarmrt.fileio import atomic_write_json

        atomic_write_json(args.json, out)
        print(f"wrote {args.json}")
    return 0
