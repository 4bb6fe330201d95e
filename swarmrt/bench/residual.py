"""``swarmrt bench residual``: latency of one residual estimate, for one agent and for 70 agents batched.

Protocol. Every model whose checkpoint is in ``--ckpt-dir`` (default: the shipped
``swarmrt/residual/checkpoints``), as the agent calls it: ``forecast(hist (B, H, 15), plan (B, T, 6))`` with
B = 1 and B = ``--agents`` (default 70), torch in eval + inference mode with ``--threads`` intra-op threads
(default 1, what each agent process uses; numpy's BLAS is limited to the same with threadpoolctl). Conditions are real windows of the dataset's test split with
``--data DIR`` or, without it, a hover history with small seeded noise. ``--repeats`` timed calls after 5
warm-up calls; median and p90 of ``perf_counter`` per call. The diffusion model is timed with its default
sampler (DDIM; row ``dm``) and again with the DDPM sampler (row ``dm-ddpm``).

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


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 2 min on the 2-core machine with the defaults (docs/bench/residual.json: 98 s of "
        "timed calls, 14 rows x 200); --realtime adds the --realtime-s run and its start-up (about 30 s). "
        "Progress bar per row on stderr when it is a terminal."
    )
    p.add_argument("--agents", type=int, default=70, help="batch size of the batched row (default 70)")
    p.add_argument("--repeats", type=int, default=200, help="timed calls per row (default 200)")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1)")
    p.add_argument("--ckpt-dir", type=Path, default=None, help="folder with <model>.pt (default: shipped)")
    p.add_argument("--data", type=Path, default=None, help="dataset folder: condition on real test windows")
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


def measure(model, b: int, repeats: int, data: Path | None) -> dict[str, float]:
    hist, plan = conditions(model, b, data)
    for _ in range(5):
        model.forecast(hist, plan)
    ts = np.empty(repeats)
    for i in range(repeats):
        tic = time.perf_counter()
        model.forecast(hist, plan)
        ts[i] = 1e3 * (time.perf_counter() - tic)
    return {"median": float(np.median(ts)), "p90": float(np.percentile(ts, 90)), "n": repeats}


def models(ckpt_dir: Path | None) -> list[tuple[str, object]]:
    from swarmrt.residual import CHECKPOINT_DIR, HoldLastResidual, ZeroResidual, make_residual

    root = ckpt_dir or CHECKPOINT_DIR
    out: list[tuple[str, object]] = [("dnmpc", ZeroResidual(8)), ("hold", HoldLastResidual(8))]
    for name in ("gp", "dnn", "gpt", "diffusion"):
        path = root / f"{name}.pt"
        if not path.is_file():
            print(f"bench residual: no {path}; skipping {name}", file=sys.stderr)
            continue
        m = make_residual(name, path)
        out.append((JSON_NAMES[name], m))
        if name == "diffusion":
            m2 = make_residual(name, path)
            m2.set_sampling(sampler="ddpm")
            out.append(("dm-ddpm", m2))
    return out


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
    from tqdm import tqdm

    jobs = [(name, model, b) for name, model in models(args.ckpt_dir) for b in (1, args.agents)]
    for name, model, b in tqdm(jobs, desc="bench residual", unit="row", file=sys.stderr, disable=None):
        lat = measure(model, b, args.repeats, args.data)
        rows.append({"method": name, "agents": b, "latency_ms": lat})
        tqdm.write(f"  {name:<8} agents={b:<3} median {lat['median']:7.3f} ms   p90 {lat['p90']:7.3f} ms")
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
    if args.realtime:
        rt = realtime_run(
            args.realtime_s, Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-bench-residual-rt"
        )
        out["realtime"] = rt
        print(f"  realtime 3-UAV DM-NMPC at 20 Hz: {rt}")
    print("(targets: dm one agent <= 5 ms, 70 agents <= 10 ms median)")
    if args.json:
        from swarmrt.fileio import atomic_write_json

        atomic_write_json(args.json, out)
        print(f"wrote {args.json}")
    return 0
