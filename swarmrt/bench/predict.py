"""``swarmrt bench predict --agents 70``: latency of one forward pass per predictor on this CPU.

Protocol: one scene of ``--agents`` agents x 8 observed frames x 3 axes (random-walk tracks, 10 Hz), every
method through its common ``predict`` interface (learned models in eval mode under ``torch.inference_mode``),
one warm-up call, then ``--repeats`` timed calls (``perf_counter``); median and p90. Learned models are
freshly initialised nets of the default width (latency does not depend on the weights) unless ``--ckpt
NAME=PATH`` gives trained ones. Thread settings are printed and stored: torch intra-op threads
(``--threads``, default 2 = this machine's cores) and numpy's BLAS as installed.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from swarmrt.bench import machine_info


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--agents", type=int, default=70, help="agents in the scene (default 70)")
    p.add_argument("--repeats", type=int, default=200, help="timed forward passes per method (default 200)")
    p.add_argument("--threads", type=int, default=2, help="torch intra-op threads (default 2)")
    p.add_argument("--ckpt", action="append", default=[], metavar="NAME=PATH", help="trained predictor(s)")
    p.add_argument("--json", type=Path, default=None, help="write results to this JSON file")


def _methods(args: argparse.Namespace) -> dict:
    from swarmrt.predictor.classical import CLASSICAL, make_classical

    out = {name: make_classical(name) for name in CLASSICAL}
    try:
        import torch
    except ImportError:
        return out
    torch.set_num_threads(args.threads)
    from swarmrt.predictor.evaluate import load_checkpoint_specs
    from swarmrt.predictor.model import LearnedPredictor, PredictorConfig
    from swarmrt.predictor.nets import MODEL_NAMES

    for name in MODEL_NAMES:
        out[{"decoupled": "ours", "coupled": "lbebm-coupled"}.get(name, name)] = LearnedPredictor(
            PredictorConfig(model=name), rate_hz=10.0
        ).eval()
    out.update(load_checkpoint_specs(args.ckpt))
    return out


def measure(method, agents: int, repeats: int, rate_hz: float = 10.0) -> dict:
    rng = np.random.default_rng(0)
    past = np.cumsum(rng.normal(size=(1, agents, 8, 3)) * 0.1, axis=2)
    mask = np.ones((1, agents), dtype=bool)
    method.predict(past, mask, rate_hz)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        method.predict(past, mask, rate_hz)
        ts.append(1e3 * (time.perf_counter() - t0))
    return {"median": float(np.median(ts)), "p90": float(np.percentile(ts, 90)), "n": repeats}


def run(args: argparse.Namespace) -> int:
    rows = [
        {
            "method": name,
            "latency_ms": measure(m, args.agents, args.repeats),
            "params_m": sum(p.numel() for p in m.parameters()) / 1e6 if hasattr(m, "parameters") else 0.0,
        }
        for name, m in _methods(args).items()
    ]
    threads = f"torch intra-op threads {args.threads}; numpy BLAS default"
    print(
        f"{'method':<14} {'params (M)':>10} {'median ms':>10} {'p90 ms':>8}   ({args.agents} agents x 8 x 3)"
    )
    for r in rows:
        lat = r["latency_ms"]
        print(f"{r['method']:<14} {r['params_m']:>10.3f} {lat['median']:>10.3f} {lat['p90']:>8.3f}")
    print(threads)
    if args.json:
        from swarmrt.fileio import atomic_write_json

        atomic_write_json(
            args.json,
            {
                "agents": args.agents,
                "methods": rows,
                "threads": threads,
                "protocol": __doc__.strip(),
                "machine": machine_info(threads),
            },
        )
        print(f"wrote {args.json}")
    return 0
