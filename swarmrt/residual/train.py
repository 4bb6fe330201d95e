"""``swarmrt train residual``: fit a residual model (diffusion | gp | dnn | gpt) on a swarmrt dataset.

Windows come from the dataset's control log (:func:`swarmrt.residual.data.windows_from_dataset`), or from a
folder of recordings (control-log CSVs, PX4 ULogs; :func:`swarmrt.residual.data.windows_from_any`, each
vehicle's ticks split 70/15/15 in time, ``--mass`` for files without Delta or mass): the train split to fit, the val split for model selection, and the test split for the final report. The model's Config
(a pydantic ``ModelConfig``) takes its defaults, then ``--config FILE.yaml`` (a mapping of Config fields), then
``--set key=value`` (``swarmrt.config.parse_overrides``: values parsed as YAML), then ``--history`` /
``--horizon``; bad keys are refused by name, in the run config's words. ``--set observer_hz=F`` trains the
residual-on-observer variant (:mod:`swarmrt.residual.observer`): the model learns Delta_{t+k} - y_DOB,t with
a DOB of cutoff F Hz, and is scored (and flown, as ``agent.residual=<model>+dob``) with y_DOB added back. Prints the
val/test force RMSE [N] (vector RMSE, :func:`swarmrt.residual.data.rmse`) of the model against the zero model
and against holding the last observed Delta, and writes the checkpoint atomically
(:func:`swarmrt.residual.learned.save_residual`) with the dataset's content hash and these metrics.

Example::

    swarmrt train residual --model gp --data /work/data/ds --out swarmrt/residual/checkpoints/gp.pt
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml

from swarmrt.config import parse_overrides
from swarmrt.residual import MODELS, residual_class


def build_config(cls: type, file: str | None, sets: list[str], history: int | None, horizon: int | None):
    """The model's Config from defaults < YAML file < ``--set`` < --history/--horizon; ConfigError (a
    ValueError) naming each bad key (``n_pionts: Extra inputs are not permitted``)."""
    values: dict = {}
    if file:
        loaded = yaml.safe_load(Path(file).read_text()) or {}
        if not isinstance(loaded, dict):
            raise ValueError(f"--config {file}: expected a mapping of {cls.name} config keys")
        values.update(loaded)
    values.update(parse_overrides(sets))
    if history is not None:
        values["history"] = history
    if horizon is not None:
        values["horizon"] = horizon
    return cls.Config.from_dict(values)


def on_observer(w, history: int, cutoff_hz: float):
    """Residual-on-observer training windows: hist (B, >= H_dob, 15) -> its last ``history`` rows, target
    (B, T, 3) -> target - y_DOB (:func:`swarmrt.residual.observer.observer_targets`)."""
    from swarmrt.residual.learned import ResidualWindows
    from swarmrt.residual.observer import observer_targets

    _, target = observer_targets(w.hist, w.target, cutoff_hz)
    return ResidualWindows(w.hist[:, w.hist.shape[1] - history :], w.plan, target, w.source)


def _fmt(m: dict) -> str:
    return (
        f"{m['rmse']:.4f} (x {m['rmse_axis'][0]:.3f}, y {m['rmse_axis'][1]:.3f}, z {m['rmse_axis'][2]:.3f})"
    )


def evaluate_splits(model, splits: dict) -> dict:
    """{split: {"model": rmse dict, "zero": ..., "hold_last": ..., "windows": n}} for non-empty splits."""
    from swarmrt.residual.data import forecast_windows, reference_rmse, rmse

    out = {}
    for name, w in splits.items():
        if w is None or not len(w):
            continue
        out[name] = {
            "windows": len(w),
            "model": rmse(forecast_windows(model, w)[0], w.target),
            **reference_rmse(w),
        }
    return out


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarmrt train residual",
        description="Fit a residual-dynamics model Delta-hat (paper §III-B) on a swarmrt dataset and write its "
        "checkpoint. Prints val/test force RMSE [N] against the zero model and against holding the last "
        "observed Delta. Duration on the 2-core machine, one thread, the full dataset: gp about 30-45 s, dnn about "
        "30 s, gpt about 2.5 min, diffusion about 6 min (swarmrt/residual/checkpoints/README.md and the "
        "checkpoints' fit_s). Progress bars on stderr (--no-progress: none).",
    )
    p.add_argument("--model", required=True, choices=list(MODELS), help="which residual model to fit")
    p.add_argument(
        "--data",
        required=True,
        type=Path,
        help="dataset folder (swarmrt dataset generate --out DIR), or a recording file or folder of control-log "
        "CSVs / PX4 .ulg (docs/RESIDUAL.md, 'Real residuals'; each vehicle split 70/15/15 in time)",
    )
    p.add_argument(
        "--mass", type=float, help="m_bar [kg] for recordings without Delta or mass (ULog: required)"
    )
    p.add_argument("--out", required=True, type=Path, help="checkpoint file to write (e.g. residual_gp.pt)")
    p.add_argument("--config", help="YAML mapping of the model's config keys")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override one config key (repeatable)"
    )
    p.add_argument("--history", type=int, help="H: observed ticks in the condition (model default otherwise)")
    p.add_argument("--horizon", type=int, help="T: forecast ticks (model default otherwise)")
    p.add_argument("--scenarios", nargs="+", help="dataset scenarios to use (default: all)")
    p.add_argument("--stride", type=int, default=1, help="window stride in control ticks for the train split")
    p.add_argument("--eval-stride", type=int, default=1, help="window stride for the val and test splits")
    p.add_argument("--max-train", type=int, help="at most this many train windows (random subset, seed 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", type=Path, help="also write the metrics as JSON here")
    return p


def main(argv: list[str] | None = None) -> int:
    import numpy as np

    from swarmrt.fileio import atomic_write_json
    from swarmrt.residual.data import data_hash, windows_from_any
    from swarmrt.residual.learned import save_residual
    from swarmrt.residual.observer import OnObserver, dob_history

    args = parser().parse_args(argv)
    try:
        cls = residual_class(args.model)
        cfg = build_config(cls, args.config, args.set, args.history, args.horizon)
    except (ValueError, OSError, ImportError, yaml.YAMLError) as exc:
        print(f"swarmrt train residual: {exc}", file=sys.stderr)
        return 2
    H, T = int(cfg.history), int(cfg.horizon)
    fc = getattr(cfg, "observer_hz", None)
    H_load = max(H, dob_history(fc)) if fc is not None else H  # the observer needs its own history
    load = {"train": args.stride, "val": args.eval_stride, "test": args.eval_stride}
    try:
        splits = {
            s: windows_from_any(args.data, H_load, T, s, args.scenarios, st, args.mass)
            for s, st in load.items()
        }
    except (ValueError, OSError) as exc:  # a bad recording names its file, line and column
        print(f"swarmrt train residual: {exc}", file=sys.stderr)
        return 2
    train = splits["train"]
    if args.max_train and len(train) > args.max_train:
        train = train.subset(
            np.sort(np.random.default_rng(0).choice(len(train), args.max_train, replace=False))
        )
    print(
        f"{args.model}: H={H} T={T}; windows train {len(train)}, val {len(splits['val'])}, "
        f"test {len(splits['test'])}; config {json.dumps(cfg.to_dict())}",
        file=sys.stderr,
    )
    if not len(train):
        print("swarmrt train residual: no training windows (dataset too short for H + T?)", file=sys.stderr)
        return 2
    model = cls(cfg)
    if fc is None:
        fit_metrics = model.fit(train, splits["val"], progress=not args.no_progress)
        flying = model
    else:  # residual on the observer: fit Delta - y_DOB on the model's own H rows, fly with y_DOB added back
        fit_metrics = model.fit(
            on_observer(train, H, fc), on_observer(splits["val"], H, fc), not args.no_progress
        )
        flying = OnObserver(model, fc)
    evals = evaluate_splits(flying, {"val": splits["val"], "test": splits["test"]})
    for name, e in evals.items():
        print(f"{name} RMSE [N] over {e['windows']} windows x {T} ticks:")
        for ref in ("model", "zero", "hold_last", "dob"):
            if ref in e:
                label = args.model if ref == "model" else ref
                print(f"  {label:10s} {_fmt(e[ref])}")
    metrics = {
        "fit": {k: v for k, v in fit_metrics.items() if k != "val"},
        "eval": evals,
        "data": str(args.data),
        "scenarios": args.scenarios,
        "train_windows": len(train),
        "stride": args.stride,
    }
    save_residual(args.out, model, data_hash(args.data, args.scenarios), metrics)
    print(f"wrote {args.out}", file=sys.stderr)
    if args.json:
        atomic_write_json(args.json, metrics)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
