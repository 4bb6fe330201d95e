"""``swarmrt eval prediction``: ADE/FDE (paper Table I) of every predictor on our dataset and real recordings.

Datasets: ``swarmrt`` (test split, all scenarios), ``swarmrt/<scenario>``; with ``--real ROOT``
(``../shared/data/real``): ``eth_ucy/<scene>`` (the test split of each leave-one-out scene, 2.5 Hz, 2-D, z = 0)
and ``eth_ucy/avg`` (unweighted mean over the five scenes), ``uzh_fpv`` (one file of each davis/snapdragon pair,
the davis one, 10 Hz, single drone). Windows: 8 observed frames, 12 predicted, stride 1 (``stride`` for the
real sets), scene-level (all agents present in the 20 frames). Methods: the classical baselines (cv, kf,
kf-ca, ukf) and every ``--ckpt NAME=PATH`` (a learned checkpoint from ``swarmrt train predictor``), each only
where its training frame rate matches the dataset's. Protocol: deterministic (one prediction per agent).
``latency_ms``: median wall time of one ``predict`` on 70 agents x 8 frames x 3 (one scene), this CPU.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from swarmrt.predictor.classical import CLASSICAL, make_classical
from swarmrt.predictor.metrics import ade_fde
from swarmrt.predictor.windows import Windows, concat_windows, windows_from_dataset

ETH_SCENES = ("eth", "hotel", "univ", "zara1", "zara2")


def latency_ms(method, rate_hz: float, agents: int = 70, repeats: int = 30) -> float:
    """Median forward-pass time [ms] for one scene of ``agents`` x 8 x 3 (``swarmrt bench predict``'s protocol)."""
    from swarmrt.bench.predict import measure

    return measure(method, agents, repeats, rate_hz)["median"]


def _row(name: str, method, w: Windows) -> dict:
    ade, fde = ade_fde(method.predict(w.past, w.mask, w.rate_hz), w.future, w.mask)
    return {
        "method": name,
        "ade_m": ade,
        "fde_m": fde,
        "protocol": "deterministic",
        "params_m": getattr(method, "params_m", 0.0),
        "gflops": None,
        "latency_ms": latency_ms(method, w.rate_hz),
        "windows": len(w),
        "agents": int(w.n_agents),
    }


def load_checkpoint_specs(ckpts: list[str]) -> dict:
    """``NAME=PATH`` specs -> {NAME: learned predictor}, each with ``params_m`` and its training ``rate``."""
    out = {}
    for spec in ckpts:
        name, sep, path = spec.partition("=")
        if not sep:
            raise ValueError(f"--ckpt expects NAME=PATH, got {spec!r}")
        from swarmrt.predictor.model import load_checkpoint

        model, ckpt = load_checkpoint(path)
        model.params_m = sum(p.numel() for p in model.parameters()) / 1e6
        model.rate = float(ckpt.get("rate_hz") or 0.0)
        out[name] = model
    return out


def _methods(ckpts: list[str]) -> dict:
    return {**{name: make_classical(name) for name in CLASSICAL}, **load_checkpoint_specs(ckpts)}


def _evaluate(windows: dict[str, Windows], methods: dict) -> dict:
    table = {}
    for ds_name, w in windows.items():
        rows = []
        for m_name, m in methods.items():
            rate = getattr(m, "rate", None)
            if rate and abs(rate - w.rate_hz) > 1e-3 * rate:
                continue  # a learned model trained at another frame rate
            if len(w):
                rows.append(_row(m_name, m, w))
        table[ds_name] = rows
    return table


def collect(data: Path | None, real: Path | None, stride_real: int = 1) -> dict[str, Windows]:
    out: dict[str, Windows] = {}
    if data is not None:
        from swarmrt.dataset.io import Dataset

        names = Dataset(data).scenarios
        parts = {n: windows_from_dataset(data, n, "test") for n in names}
        out["swarmrt"] = concat_windows(list(parts.values()))
        out.update({f"swarmrt/{n}": w for n, w in parts.items()})
    if real is not None:
        from swarmrt.predictor.windows import windows_from_eth_ucy, windows_from_recording

        for scene in ETH_SCENES:
            if (real / "eth_ucy" / scene / "test").is_dir():
                out[f"eth_ucy/{scene}"] = windows_from_eth_ucy(
                    real / "eth_ucy", scene, "test", stride=stride_real
                )
        uzh = sorted((real / "uzh_fpv_10hz").glob("*_davis_*"))
        if uzh:
            from swarmrt.importers import load_pose_csv

            out["uzh_fpv"] = concat_windows(
                [windows_from_recording(load_pose_csv(p), 8, 12, stride_real) for p in uzh]
            )
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", type=Path, default=None, help="our dataset folder (test split)")
    p.add_argument("--real", type=Path, default=None, help="real recordings root, e.g. ../shared/data/real")
    p.add_argument("--ckpt", action="append", default=[], metavar="NAME=PATH", help="learned predictor(s)")
    p.add_argument("--stride", type=int, default=1, help="window stride on the real sets")
    p.add_argument("--json", type=Path, default=None, help="write Table I as JSON")


def run(args: argparse.Namespace) -> int:
    if args.data is None and args.real is None:
        print("swarmrt eval prediction: give --data and/or --real", file=sys.stderr)
        return 2
    table = _evaluate(collect(args.data, args.real, args.stride), _methods(args.ckpt))
    eth = [table[f"eth_ucy/{s}"] for s in ETH_SCENES if f"eth_ucy/{s}" in table]
    if eth:
        avg = []
        for m in {r["method"] for rows in eth for r in rows}:
            rs = [r for rows in eth for r in rows if r["method"] == m]
            if len(rs) == len(eth):
                avg.append(
                    {
                        **rs[0],
                        "ade_m": float(np.mean([r["ade_m"] for r in rs])),
                        "fde_m": float(np.mean([r["fde_m"] for r in rs])),
                        "windows": None,
                        "agents": None,
                    }
                )
        table["eth_ucy/avg"] = sorted(avg, key=lambda r: r["method"])
    for ds, rows in table.items():
        print(f"\n{ds}")
        print(f"  {'method':<12} {'params (M)':>10} {'latency 70x8x3 (ms)':>20} {'ADE':>7} {'FDE':>7}")
        for r in rows:
            print(
                f"  {r['method']:<12} {r['params_m']:>10.3f} {r['latency_ms']:>20.2f} {r['ade_m']:>7.3f} "
                f"{r['fde_m']:>7.3f}"
            )
    print("\n(metres; deterministic, one prediction per agent; GFLOPs not measured)")
    if args.json:
        from swarmrt.fileio import atomic_write_json

        atomic_write_json(args.json, {"datasets": table, "protocol": __doc__.strip()})
        print(f"wrote {args.json}")
    return 0
