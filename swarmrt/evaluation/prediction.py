"""``swarmrt eval prediction``: ADE/FDE (paper Table I) of every predictor on our dataset and real recordings.

Datasets: ``swarmrt`` (test split, all scenarios), ``swarmrt/<scenario>``; with ``--real ROOT``
(``../shared/data/real``): ``eth_ucy/<scene>`` (the test split of each leave-one-out scene, 2.5 Hz, 2-D, z = 0)
and ``eth_ucy/avg`` (unweighted mean over the five scenes), ``uzh_fpv`` (one file of each davis/snapdragon pair,
the davis one, 10 Hz, single drone, 3-D). Windows: 8 observed frames, 12 predicted, stride 1 (``--stride`` for
the real sets), scene-level (all agents present in the 20 frames).

``--recordings DIR|FILE ...``: any folders of pose recordings in the importers' formats (PX4 ``.ulg``, EuRoC /
TUM / UZH-FPV pose files, the plain track CSV ``t,id,x,y,z``), one dataset key per folder (files join their
parent folder's key), each file resampled to 10 Hz and cut into 8 -> 12 frame windows that never cross a file
(``swarmrt.predictor.recordings``). ``--split test`` keeps only the files that split holds out (whole files or
dates, never windows; the split that ``ours-real`` was trained and the gates calibrated with); ``all`` (default)
scores every file. Every recordings table also has constant position ``cp`` next to ``cv``; ``<folder>/moving``
is the same files' agent-windows that move more than 0.1 m over the 12 predicted frames.

Methods: the classical baselines (cv, kf, kf-ca, ukf) and the learned checkpoints: every ``--ckpt NAME=PATH``,
or without ``--ckpt`` the shipped ones (``swarmrt/predictor/checkpoints/<method>.pt``, trained on our dataset at
10 Hz, so also applied without retraining to ``uzh_fpv``). ``eth_ucy/<scene>`` additionally gets the per-scene
checkpoints ``<method>-<scene>.pt`` of ``--eth-ckpt-dir`` (default: the shipped ``checkpoints/eth_ucy``). A
learned method is evaluated only where its training frame rate matches the dataset's.

Protocol per row: ``deterministic`` (one prediction per agent; multimodal nets: top-scoring mode / latent at
z = 0; the diffusion refiner ``ours-ddim``/``ours-ddpm``: coarse + the mean of its ``samples`` corrections) and,
for multimodal methods, also ``best-of-S`` (S = ``--samples``, default 20: per agent the minimum ADE and,
separately, the minimum FDE over S samples) and ``best-of-S-joint`` (one sample index for all agents of a window,
the one minimising the window's mean ADE, resp. FDE; ``swarmrt.predictor.metrics``). The same S samples give the
JSON's ``calibration`` {dataset: {method: summary}} (spread vs error, coverage of the S-sample range per horizon
step; ``swarmrt.predictor.calibration``) and the ``--calibration-png`` figure. ``params_m``: million parameters; ``gflops``: one forward
on 70 agents x 8 x 3 counted by ``torch.utils.flop_counter`` (None for the numpy baselines); ``latency_ms``:
median wall time of that call (one scene, this CPU, torch threads as set by ``--threads``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from swarmrt.evaluation.common import add_html_argument, write_html
from swarmrt.predictor.methods import (
    CKPT_DIR,
    classical_methods,
    gflops,
    load_checkpoint_specs,
    n_samples,
    order_key,
    real_specs,
    reference_methods,
    scene_specs,
    shipped_specs,
)
from swarmrt.predictor.metrics import per_agent, protocol
from swarmrt.predictor.timing import measure
from swarmrt.predictor.windows import Windows, concat_windows, windows_from_dataset

ETH_SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
_CACHE: dict = {}


def latency_ms(method, rate_hz: float, agents: int = 70, repeats: int = 30) -> float:
    """Median forward-pass time [ms] for one scene of ``agents`` x 8 x 3 (``swarmrt bench predict``'s protocol)."""
    return measure(method, agents, repeats, rate_hz)["median"]


def _cost(name: str, method, rate_hz: float, samples: int) -> tuple[float, float | None]:
    """(latency ms, GFLOPs) of one 70-agent scene, cached per method / protocol / rate."""
    key = (name, id(method), samples, rate_hz)
    if key not in _CACHE:
        lat = measure(method, 70, 30, rate_hz, samples=samples)["median"]
        _CACHE[key] = (lat, gflops(method, 70, rate_hz, samples))
    return _CACHE[key]


def _score(method, w: Windows, samples: int, chunk: int = 64, cal=None) -> dict[str, tuple[float, float]]:
    """-> {protocol: (ADE, FDE)} [m] over present agents, predicting ``chunk`` windows at a time (bounded
    memory). ``samples`` > 1: one ``predict_samples`` call per chunk gives ``best-of-S`` (per-agent minima) and
    ``best-of-S-joint`` (one sample index per window); ``cal`` (a ``Calibration``) also gets those samples."""
    from swarmrt.predictor.metrics import joint_per_agent

    errs: dict[str, list] = {}
    for i in range(0, len(w), chunk):
        sl = slice(i, i + chunk)
        past, mask, fut = w.past[sl], w.mask[sl], w.future[sl]
        if not mask.any():
            continue
        if samples > 1:
            pred = method.predict_samples(past, mask, w.rate_hz, samples)
            parts = {protocol(samples): per_agent(pred, fut, mask)}
            parts[protocol(samples, joint=True)] = joint_per_agent(pred, fut, mask)
            if cal is not None:
                cal.add(pred[mask], fut[mask])
        else:
            parts = {protocol(1): per_agent(method.predict(past, mask, w.rate_hz), fut, mask)}
        for k, v in parts.items():
            errs.setdefault(k, []).append(v)
    return {
        k: (float(np.concatenate([a for a, _ in v]).mean()), float(np.concatenate([f for _, f in v]).mean()))
        for k, v in errs.items()
    }


def _rows(name: str, method, w: Windows, samples: int, cal: dict | None = None) -> list[dict]:
    """Table rows of one method on one dataset; multimodal methods add their calibration summary to ``cal``."""
    from swarmrt.predictor.calibration import Calibration

    out = []
    for s in sorted({1, samples if n_samples(method) > 1 else 1}):
        acc = Calibration() if s > 1 and cal is not None else None
        scores = _score(method, w, s, cal=acc)
        if acc is not None:
            cal[name] = acc.summary()
        lat, gf = _cost(name, method, w.rate_hz, s if s > 1 else 0)
        for prot, (ade, fde) in scores.items():
            out.append(
                {
                    "method": name,
                    "ade_m": ade,
                    "fde_m": fde,
                    "protocol": prot,
                    "params_m": float(getattr(method, "params_m", 0.0) or 0.0),
                    "gflops": gf,
                    "latency_ms": lat,
                    "windows": len(w),
                    "agents": int(w.n_agents),
                }
            )
    return out


def _evaluate(
    windows: dict[str, Windows], methods: dict, samples: int = 20, scene_methods=None, calibration=None
) -> dict:
    """{dataset: rows}; ``scene_methods(ds_name) -> {name: method}`` adds per-dataset methods (ETH/UCY);
    ``calibration`` (a dict) receives {dataset: {method: Calibration.summary()}} of the multimodal methods."""
    from tqdm import tqdm

    table = {}
    for ds_name, w in tqdm(
        windows.items(), desc="eval prediction", unit="dataset", file=sys.stderr, disable=None
    ):
        ms = {**methods, **(scene_methods(ds_name) if scene_methods else {})}
        rows, cal = [], {}
        for m_name in sorted(ms, key=order_key):
            m = ms[m_name]
            rate = getattr(m, "rate", None)
            if rate and abs(rate - w.rate_hz) > 1e-3 * rate:
                continue  # a learned model trained at another frame rate
            if len(w):
                rows.extend(_rows(m_name, m, w, samples, cal))
        table[ds_name] = rows
        if calibration is not None and cal:
            calibration[ds_name] = cal
    return table


def collect(
    data: Path | None, real: Path | None, stride_real: int = 1, per_scenario: bool = True
) -> dict[str, Windows]:
    out: dict[str, Windows] = {}
    if data is not None:
        from swarmrt.dataformat import Dataset

        names = Dataset(data).scenarios
        parts = {n: windows_from_dataset(data, n, "test") for n in names}
        out["swarmrt"] = concat_windows(list(parts.values()))
        if per_scenario:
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
            from swarmrt.dataset.importers import load_pose_csv

            out["uzh_fpv"] = concat_windows(
                [windows_from_recording(load_pose_csv(p), 8, 12, stride_real) for p in uzh]
            )
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 5-10 min on an idle 2-core machine for --data on our dataset (about 1,100 test "
        "windows; estimated from the per-call latencies in docs/bench/prediction_refiner.json, where the "
        "refiner rows ours-ddpm/ours-ddim dominate); --real adds the real sets. Under load torch's threads "
        "make it far slower. Progress bar per dataset on stderr when it is a terminal."
    )
    p.add_argument("--data", type=Path, default=None, help="our dataset folder (test split)")
    p.add_argument("--real", type=Path, default=None, help="real recordings root, e.g. ../shared/data/real")
    p.add_argument(
        "--ckpt",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="learned predictor(s); default: the shipped swarmrt/predictor/checkpoints/*.pt",
    )
    p.add_argument(
        "--eth-ckpt-dir",
        type=Path,
        default=CKPT_DIR / "eth_ucy",
        help="folder of per-scene ETH/UCY checkpoints <method>-<scene>.pt (default: the shipped ones)",
    )
    p.add_argument(
        "--recordings",
        nargs="+",
        default=[],
        type=Path,
        metavar="DIR",
        help="folders (or files) of pose recordings; one dataset key per folder",
    )
    p.add_argument(
        "--split",
        choices=("all", "train", "val", "test"),
        default="all",
        help="with --recordings: score only the files of this whole-file split (default all)",
    )
    p.add_argument("--classical-only", action="store_true", help="no learned checkpoints")
    p.add_argument(
        "--samplers",
        default="ddim,ddpm",
        help="rows of a refiner checkpoint: ddim, ddpm or ddim,ddpm (default)",
    )
    p.add_argument(
        "--no-per-scenario",
        action="store_true",
        help="score our test split as a whole only (no swarmrt/<scenario>)",
    )
    p.add_argument("--samples", type=int, default=20, help="S for the best-of-S rows of multimodal methods")
    p.add_argument("--stride", type=int, default=1, help="window stride on the real sets")
    p.add_argument("--threads", type=int, default=2, help="torch intra-op threads (default 2)")
    p.add_argument("--json", type=Path, default=None, help="write Table I as JSON")
    p.add_argument(
        "--calibration-png",
        type=Path,
        default=None,
        help="write the calibration figure of the sampling methods (dataset swarmrt, else the first) as PNG",
    )
    add_html_argument(p)


def _average(table: dict) -> list[dict]:
    eth = [table[f"eth_ucy/{s}"] for s in ETH_SCENES if f"eth_ucy/{s}" in table]
    avg = []
    keys = {(r["method"], r["protocol"]) for rows in eth for r in rows}
    for m, prot in sorted(keys, key=lambda k: (order_key(k[0]), k[1] != "deterministic", k[1])):
        rs = [r for rows in eth for r in rows if (r["method"], r["protocol"]) == (m, prot)]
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
    return avg


def _print(table: dict) -> None:
    for ds, rows in table.items():
        print(f"\n{ds}")
        print(
            f"  {'method':<14} {'protocol':<13} {'params (M)':>10} {'GFLOPs':>8} {'latency (ms)':>12} "
            f"{'ADE':>7} {'FDE':>7}"
        )
        for r in rows:
            gf = "-" if r["gflops"] is None else f"{r['gflops']:.4f}"
            print(
                f"  {r['method']:<14} {r['protocol']:<13} {r['params_m']:>10.3f} {gf:>8} "
                f"{r['latency_ms']:>12.2f} {r['ade_m']:>7.3f} {r['fde_m']:>7.3f}"
            )
    print("\n(metres; latency/GFLOPs: one scene of 70 agents x 8 x 3 on this CPU)")


def _recordings(args: argparse.Namespace, windows: dict) -> dict:
    """Add the ``--recordings`` folders (and their ``/moving`` subsets) to ``windows``; -> {key: info}.
    ValueError (the message for the user) for a missing path or a key that clashes with another dataset."""
    from swarmrt.predictor.recordings import moving, recording_windows

    try:
        rec, info = recording_windows(args.recordings, args.split, stride=args.stride)
    except FileNotFoundError as e:
        raise ValueError(str(e)) from None
    for key, inf in info.items():
        for name, why in inf["skipped"].items():
            print(f"{key}: skipped {name}: {why}", file=sys.stderr)
    clash = set(rec) & set(windows)
    if clash:
        raise ValueError(f"recordings folder name(s) {sorted(clash)} clash with other datasets")
    for key in list(rec):
        mov = moving(rec[key])
        if len(mov):
            rec[f"{key}/moving"] = mov
            info[f"{key}/moving"] = {"of": key, "min_disp_m": 0.1}
    windows.update(rec)
    return info


def run(args: argparse.Namespace) -> int:
    if args.data is None and args.real is None and not args.recordings:
        print("swarmrt eval prediction: give --data, --real and/or --recordings", file=sys.stderr)
        return 2
    methods = classical_methods()
    windows = collect(args.data, args.real, args.stride, not args.no_per_scenario)
    try:
        rec_info = _recordings(args, windows) if args.recordings else {}
    except ValueError as e:
        print(f"swarmrt eval prediction: {e}", file=sys.stderr)
        return 2
    refs = {"cp": reference_methods()["cp"]}
    eth_dir = None if args.classical_only else args.eth_ckpt_dir
    cache: dict = {}

    def scene_methods(ds_name: str) -> dict:
        if ds_name in rec_info:
            return refs
        if eth_dir is None or not ds_name.startswith("eth_ucy/"):
            return {}
        scene = ds_name.split("/", 1)[1]
        if scene not in cache:
            cache[scene] = load_checkpoint_specs(scene_specs(eth_dir, scene))
        return cache[scene]

    if not args.classical_only:
        try:
            import torch
        except ImportError:
            print("swarmrt eval prediction: torch not installed, classical baselines only", file=sys.stderr)
            eth_dir = None
        else:
            torch.set_num_threads(args.threads)
            specs = args.ckpt or shipped_specs() + real_specs()
            methods.update(load_checkpoint_specs(specs, tuple(args.samplers.split(","))))

    calibration: dict = {}
    table = _evaluate(windows, methods, args.samples, scene_methods, calibration)
    if any(k.startswith("eth_ucy/") for k in table):
        table["eth_ucy/avg"] = _average(table)
    _print(table)
    if args.json:
        from swarmrt.fileio import atomic_write_json

        out = {"datasets": table, "protocol": __doc__.strip()}
        if calibration:
            out["calibration"] = calibration
        if rec_info:
            out["recordings"] = rec_info
            out["recording_paths"] = [str(p) for p in args.recordings]
        atomic_write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.calibration_png and calibration:
        from swarmrt.predictor.calibration import plot

        ds = "swarmrt" if "swarmrt" in calibration else next(iter(calibration))
        print(f"wrote {plot(calibration[ds], args.calibration_png, f'{ds}: calibration of the samples')}")
    write_html(args, "prediction", table, None, __doc__.strip())  # no figure: one table per dataset
    return 0
