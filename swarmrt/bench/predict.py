"""``swarmrt bench predict --agents 70``: latency of one forward pass per predictor on this CPU.

Protocol: one scene of ``--agents`` agents x 8 observed frames x 3 axes (random-walk tracks, 10 Hz), every
method through its common ``predict`` interface (learned models in eval mode under ``torch.inference_mode``),
one warm-up call, then ``--repeats`` timed calls (``perf_counter``); median and p90. Multimodal methods get a
second row, ``protocol: best-of-S``, timing ``predict_samples`` with S = ``--samples`` (default 20); ``samples``
in the JSON = the samples drawn per agent in that call (the refiner's deterministic row: its mean of
``cfg.samples``; the refiner's best-of-S row: S samples in one batched forward pass per denoising step). Learned
models are the shipped checkpoints (``swarmrt/predictor/checkpoints/*.pt``) or every ``--ckpt NAME=PATH``;
every learned architecture without one is a freshly initialised net of the default width (latency does not
depend on the weights; ``trained: false`` in the JSON). Thread settings are printed and stored: torch
intra-op threads (``--threads``, default 2 = this machine's cores) and numpy's BLAS as installed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from swarmrt.bench import machine_info
from swarmrt.predictor.timing import measure


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 1-3 min on an idle 2-core machine with the defaults (docs/bench/predict.json: 15 s "
        "of timed calls for its 14 rows, 200 each; the refiner rows ours-ddpm/ours-ddim add about 0.5-2 min, "
        "scaled from docs/bench/prediction_refiner.json). Under load torch's threads make it far slower (over"
        " 15 min seen on 2026-12-15 at load 9). Progress bar per row on stderr when it is a terminal."
    )
    p.add_argument("--agents", type=int, default=70, help="agents in the scene (default 70)")
    p.add_argument("--repeats", type=int, default=200, help="timed forward passes per method (default 200)")
    p.add_argument("--threads", type=int, default=2, help="torch intra-op threads (default 2)")
    p.add_argument("--samples", type=int, default=20, help="S for the best-of-S rows (default 20)")
    p.add_argument("--ckpt", action="append", default=[], metavar="NAME=PATH", help="trained predictor(s)")
    p.add_argument("--json", type=Path, default=None, help="write results to this JSON file")
    p.add_argument("--samplers", default="ddim,ddpm", help="rows of a refiner checkpoint (default ddim,ddpm)")
    p.add_argument("--only", default="", help="comma-separated method names to time (default: all)")


def _methods(args: argparse.Namespace) -> dict:
    from swarmrt.predictor.methods import classical_methods

    out = classical_methods()
    try:
        import torch
    except ImportError:
        return out
    torch.set_num_threads(args.threads)
    from swarmrt.predictor.methods import load_checkpoint_specs, shipped_specs
    from swarmrt.predictor.model import LearnedPredictor, PredictorConfig
    from swarmrt.predictor.nets import METHOD_NAMES, MODEL_NAMES

    trained = load_checkpoint_specs(args.ckpt or shipped_specs(), tuple(args.samplers.split(",")))
    for m in trained.values():
        m.trained = True
    for name in MODEL_NAMES:
        key = METHOD_NAMES.get(name, name)
        if key not in trained:
            m = LearnedPredictor(PredictorConfig(model=name), rate_hz=10.0).eval()
            m.params_m = sum(p.numel() for p in m.parameters()) / 1e6
            m.samples = m.cfg.samples if m.multimodal else 1
            m.trained = False
            out[key] = m
    out.update(trained)
    return out


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from swarmrt.predictor.methods import n_samples, order_key
    from swarmrt.predictor.metrics import protocol

    methods = _methods(args)
    if args.only:
        keep = set(args.only.split(","))
        methods = {k: v for k, v in methods.items() if k in keep}
    rows = []
    jobs = [
        (n, s)
        for n in sorted(methods, key=order_key)
        for s in sorted({1, args.samples if n_samples(methods[n]) > 1 else 1})
    ]
    for name, s in tqdm(jobs, desc="bench predict", unit="row", file=sys.stderr, disable=None):
        m = methods[name]
        rows.append(
            {
                "method": name,
                "protocol": protocol(s),
                "samples": s if s > 1 else int(getattr(m, "mean_of", 1)),
                "latency_ms": measure(m, args.agents, args.repeats, samples=s if s > 1 else 0),
                "params_m": float(getattr(m, "params_m", 0.0) or 0.0),
                "trained": bool(getattr(m, "trained", False)),
            }
        )
    threads = f"torch intra-op threads {args.threads}; numpy BLAS default"
    print(
        f"{'method':<14} {'protocol':<13} {'params (M)':>10} {'median ms':>10} {'p90 ms':>8}"
        f"   ({args.agents} agents x 8 x 3)"
    )
    for r in rows:
        lat = r["latency_ms"]
        print(
            f"{r['method']:<14} {r['protocol']:<13} {r['params_m']:>10.3f} {lat['median']:>10.3f} "
            f"{lat['p90']:>8.3f}"
        )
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
