"""``swarmrt eval residual --data DIR [--data DIR2 ...] [--json F]``: offline force-forecast error of every
residual method on recorded flights.

Each ``--data`` is one recording folder: control-log CSVs and/or PX4 ``.ulg`` files
(:func:`swarmrt.residual.data.logs_from_recordings`; ``--mass`` for files without Delta or mass, required for
ULogs; ``--ulog-ticks`` which ULog ticks to keep), or a swarmrt dataset folder (its ``--split``, default test).
Recording folders are scored on all their windows (no split: the models were not trained on them).

Protocol: windows with H = the largest history of the methods scored (l1: 40 rows) and T = 8, stride
``--stride``; every method sees the same windows, each fed its own last ``history`` rows. The condition's
plan is the **logged future** (p, v) of ticks t .. t+T-1, as in training (:mod:`swarmrt.residual.base`): in
flight it would be the previous NMPC solution. Score = force RMSE [N] (vector RMSE over windows and ticks,
:func:`swarmrt.residual.data.rmse`) of the whole T-tick forecast (``horizon``) and of its first row
(``first``), against the recorded Delta. Methods: the eval names of :data:`swarmrt.evaluation.common.METHODS`
(``dnmpc`` is the zero model); learned ones are skipped, and listed, when their checkpoint is missing.
Sampling models (diffusion) restart their generator at ``cfg.seed`` for each folder.

JSON rows: ``{"dataset", "method", "residual", "windows", "force_rmse_n": {"first", "horizon"}}`` (null RMSE
for 0 windows), plus ``recordings`` (per folder: files and their import notes) and ``skipped``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from swarmrt.evaluation.common import METHODS, command_line, parse_methods, provenance, write_json
from swarmrt.residual import CHECKPOINT_DIR, NO_CHECKPOINT, checkpoint_file, make_residual

HORIZON = 8


def load_models(methods: list[str], ckpt_dir: Path | None) -> tuple[dict, list[str]]:
    """{eval name: model} for the methods whose checkpoint exists; the others' names as skipped."""
    models, skipped = {}, []
    for m in methods:
        name = METHODS[m]
        if name in NO_CHECKPOINT:
            models[m] = make_residual(name, None, HORIZON)
            continue
        path = (ckpt_dir or CHECKPOINT_DIR) / checkpoint_file(name)
        if path.is_file():
            models[m] = make_residual(name, path, HORIZON)
        else:
            skipped.append(m)
    return models, skipped


def folder_windows(path: Path, history: int, args) -> tuple:
    """(windows (hist (B, history, 15), plan (B, 8, 6), target (B, 8, 3)), notes) of one --data folder."""
    from swarmrt.residual.data import (
        is_recording_dir,
        logs_from_recordings,
        windows_from_any,
        windows_from_logs,
    )

    if not is_recording_dir(path):
        w = windows_from_any(path, history, HORIZON, args.split, None, args.stride)
        return w, {"format": "swarmrt dataset", "split": args.split}
    logs = logs_from_recordings(path, args.mass, 0.05, args.ulog_ticks)
    w = windows_from_logs(logs, history, HORIZON, None, args.stride)
    return w, {"format": "recordings", "files": [getattr(lg, "meta", {}) for lg in logs]}


def reseed(model) -> None:
    """Restart a sampling model's noise generator (diffusion: ``cfg.seed``), so each folder's score is
    reproducible on its own; deterministic models are untouched."""
    inner = getattr(model, "inner", model)  # OnObserver wraps the learned model
    if getattr(inner, "generator", None) is not None:
        inner.generator.manual_seed(inner.cfg.seed)


def score_folder(models: dict, path: Path, args) -> tuple[list[dict], dict]:
    from swarmrt.residual.sweep import _score

    H = max(m.history for m in models.values())
    w, notes = folder_windows(path, H, args)
    rows = []
    for name, model in models.items():
        reseed(model)
        s = _score(model, w) if len(w) else {"horizon": None, "one_step": None}
        rows.append(
            {
                "dataset": str(path),
                "method": name,
                "residual": METHODS[name],
                "windows": len(w),
                "force_rmse_n": {"first": s["one_step"], "horizon": s["horizon"]},
            }
        )
    return rows, {"dataset": str(path), "windows": len(w), "history": H, **notes}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 5 min on the 2-core machine (shared with other jobs, 2026-12-21) for the three folders "
        "of docs/bench/residual_real.json (6,336 windows each for the two simulator folders, every method); "
        "the diffusion rows take most of it."
    )
    p.add_argument("--data", required=True, type=Path, action="append", help="recording or dataset folder")
    p.add_argument("--methods", default=",".join(METHODS), help=f"comma list from {', '.join(METHODS)}")
    p.add_argument("--ckpt-dir", type=Path, help="checkpoints folder (default: the shipped ones)")
    p.add_argument("--mass", type=float, help="m_bar [kg] for recordings without Delta (ULog: required)")
    p.add_argument("--ulog-ticks", default="airborne", choices=("airborne", "armed", "all"))
    p.add_argument("--split", default="test", choices=("train", "val", "test"), help="for dataset folders")
    p.add_argument("--stride", type=int, default=1, help="window stride [ticks]")
    p.add_argument("--json", type=Path, help="write rows and notes here")


def _cell(x: float | None) -> str:
    return "—" if x is None else f"{x:.4f}"


def run(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(1)
    methods = parse_methods(args.methods)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        print(
            f"swarmrt eval residual: unknown method(s) {unknown}; from {', '.join(METHODS)}", file=sys.stderr
        )
        return 2
    models, skipped = load_models(methods, args.ckpt_dir)
    rows, notes = [], []
    for path in args.data:
        try:
            r, n = score_folder(models, path, args)
        except (ValueError, OSError) as exc:
            print(f"swarmrt eval residual: {exc}", file=sys.stderr)
            return 2
        rows += r
        notes.append(n)
    print(
        "| dataset | method | windows | force RMSE first [N] | force RMSE horizon [N] |\n|---|---|---|---|---|"
    )
    for r in rows:
        f = r["force_rmse_n"]
        print(
            f"| {r['dataset']} | {r['method']} | {r['windows']} | {_cell(f['first'])} | {_cell(f['horizon'])} |"
        )
    if skipped:
        print(f"skipped (no checkpoint): {', '.join(skipped)}", file=sys.stderr)
    payload = {
        "command": command_line(args, "residual"),
        "rows": rows,
        "recordings": notes,
        "skipped": skipped,
    }
    write_json(args.json, {**payload, "provenance": provenance()})
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarmrt eval residual", description=__doc__)
    add_arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
