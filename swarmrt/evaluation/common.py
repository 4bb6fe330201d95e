"""What ``swarmrt eval control|formation|noise|horizon`` share: methods, closed-loop cases run in spawned worker
processes, mean ± std over seeds, tables and JSON.

Methods (JSON names, paper Tables III-IV): ``dnmpc`` nominal DNMPC (zero residual), ``gp``, ``dnn``, ``gpt``,
``dm`` (diffusion: DM-NMPC); each learned one flies with its checkpoint (``--ckpt-dir DIR`` holding
``<model>.pt``; default the shipped ``swarmrt/residual/checkpoints``). Seeds: evaluation seed s runs the
config with ``seed = EVAL_SEED0 + s`` (paths, gusts and noise all differ from the dataset's seed 0, on which
the models were trained). Per run (in-process lockstep, :func:`swarmrt.run.inprocess.run_inprocess`), after
``skip_s`` of warm-up:

* ``tracking_err_m``: RMS over ticks and UAVs of ``||p - p_ref||`` (3-D), p the TRUE position
  (``RunRecord.true_pos``, never the noisy, delayed estimate the agents got with ``sim.disturbances.sensor``
  on); ``z_tracking_err_m`` the same in z; ``z_pass_err_m`` in z over the ticks and UAVs under a pass only
  (:func:`swarmrt.evaluation.paired.pass_mask`; None where there are none) and ``pass_ticks`` their number;
* ``force_err_n``: RMS over ticks and UAVs of ``||Delta-hat_t - Delta_t||`` (3-D), Delta-hat the first row of the
  forecast the NMPC used at tick t, Delta the simulator's true residual over that tick (for ``dnmpc``,
  Delta-hat = 0, so this is the RMS residual itself); ``force_err_horizon_n`` the same over every row j of that
  forecast against Delta_{t+j} (the whole forecast, :func:`swarmrt.evaluation.paired.horizon_force_err`);
* ``formation_rmse_m``: RMS of ``C_ij = ||p_i - p_j|| - d_ref`` over the formation pairs (paper eq. 1);
* ``min_separation_m`` and ``separation_violations`` / ``separation_violation_events`` (true pair distance below
  ``nmpc.d_min``, whole run; :func:`swarmrt.evaluation.paired.separation_violations`);
* ``pairing_key``: the hash of the trial's config without its residual model (paired trials share it).

Rows add ``paired_vs`` (paired per-seed differences against every other method of the cell, bootstrap 95 % CI
and wins: :mod:`swarmrt.evaluation.paired`) and ``training_seed`` (the ``seed`` of the learned method's
checkpoint config; None for the methods without a checkpoint).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import platform
import shlex
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from swarmrt.residual import CHECKPOINT_DIR, NO_CHECKPOINT, base_model, checkpoint_file

METHODS: dict[str, str] = {
    "dnmpc": "zero",
    "hold": "hold",  # reference, not in the paper: the last observed residual held over the horizon
    "gp": "gp",
    "dnn": "dnn",
    "gpt": "gpt",
    "dm": "diffusion",
    "dob": "dob",  # low-pass disturbance observer (swarmrt/residual/observer.py), cutoff by the val sweep
    "l1": "l1",  # L1-adaptive estimate (swarmrt/residual/l1.py)
    "dm-fast": "diffusion-fast",  # the shipped diffusion checkpoint with the fast sampler
    "dnn+dob": "dnn+dob",  # residual on the observer (Neural-Fly structure), checkpoint dnn+dob.pt
    "dm+dob": "diffusion+dob",  # checkpoint diffusion+dob.pt
}
EVAL_SEED0 = 1000


def method_tree(method: str, ckpt_dir: Path | None) -> dict[str, Any]:
    """Config overrides that select ``method``'s residual model."""
    model = METHODS[method]
    if model in NO_CHECKPOINT:
        return {"agent": {"residual": model}}
    path = (ckpt_dir or CHECKPOINT_DIR) / checkpoint_file(model)
    return {"agent": {"residual": model, "residual_ckpt": str(path)}}


def check_methods(methods: Sequence[str], ckpt_dir: Path | None) -> None:
    """Fail early, naming the method and how to make its checkpoint, if one cannot fly."""
    for m in methods:
        if m not in METHODS:
            raise SystemExit(f"--methods: unknown method {m!r} (choose from {', '.join(METHODS)})")
        if METHODS[m] in NO_CHECKPOINT:
            continue
        path = Path(method_tree(m, ckpt_dir)["agent"]["residual_ckpt"])
        if not path.is_file():
            obs = " --set observer_hz=1.0" if METHODS[m].endswith("+dob") else ""  # residual on the observer
            raise SystemExit(
                f"method {m}: checkpoint {path} not found; make it with "
                f"`swarmrt train residual --model {base_model(METHODS[m])} --data DIR --out {path}{obs}`"
            )


def training_seed(method: str, ckpt_dir: Path | None) -> int | None:
    """The training seed stored in ``method``'s checkpoint config (None: no checkpoint, or no seed stored)."""
    tree = method_tree(method, ckpt_dir)["agent"]
    if "residual_ckpt" not in tree:
        return None
    import torch

    seed = torch.load(tree["residual_ckpt"], weights_only=True, map_location="cpu")["config"].get("seed")
    return None if seed is None else int(seed)


def add_row_fields(rows: list[dict], trials: list[dict], cell_keys: Sequence[str], metrics: Sequence[str],
                   ckpt_dir: Path | None) -> None:  # fmt: skip
    """``paired_vs`` on ``metrics`` within each cell (:func:`swarmrt.evaluation.paired.add_paired`) and
    ``training_seed`` of every row, in place."""
    from swarmrt.evaluation.paired import add_paired

    add_paired(rows, trials, cell_keys, metrics)
    seeds = {m: training_seed(m, ckpt_dir) for m in dict.fromkeys(r["method"] for r in rows)}
    for r in rows:
        r["training_seed"] = seeds[r["method"]]


@dataclass
class Case:
    """One closed-loop run: ``labels`` (e.g. method, scenario, seed) and the RunConfig tree."""

    labels: dict[str, Any]
    tree: dict[str, Any]
    skip_s: float = 2.0
    traces: bool = False  # also return the pair-distance time series
    result: dict[str, Any] = field(default_factory=dict)


def run_case(case: Case) -> dict[str, Any]:
    """Worker: run one case in-process and reduce it to metrics (plus traces if asked)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    from swarmrt.config import RunConfig
    from swarmrt.evaluation.paired import (
        PASS_RADIUS_WIDTHS,
        horizon_force_err,
        pairing_key,
        pass_mask,
        separation_violations,
    )
    from swarmrt.metrics import constrained_pairs, formation_rmse, pair_distances
    from swarmrt.run.inprocess import run_inprocess

    cfg = RunConfig.model_validate(case.tree)
    rec = run_inprocess(cfg)
    k0 = int(round(case.skip_s / cfg.nmpc.dt))
    d_ref = rec.agents[0].d_ref
    pairs = constrained_pairs(d_ref)
    pos = rec.pos if rec.true_pos is None else rec.true_pos  # scored on the truth, not the sensor estimate
    err = pos[k0:] - rec.ref[k0:]
    track = np.linalg.norm(err, axis=-1)
    ferr = np.linalg.norm(rec.delta_hat[k0:] - rec.residual[k0:], axis=-1)
    passes = pass_mask(rec.ref[k0:], PASS_RADIUS_WIDTHS * cfg.sim.disturbances.downwash.width)
    sep = separation_violations(pos, cfg.nmpc.d_min)
    solve = np.concatenate([a.ctrl.stats.solve_ms for a in rec.agents])
    out: dict[str, Any] = {
        **case.labels,
        "pairing_key": pairing_key(case.tree),
        "tracking_err_m": float(np.sqrt(np.mean(track**2))),
        "z_tracking_err_m": float(np.sqrt(np.mean(err[..., 2] ** 2))),
        "z_pass_err_m": float(np.sqrt(np.mean(err[..., 2][passes] ** 2))) if passes.any() else None,
        "pass_ticks": int(passes.sum()),
        "force_err_n": float(np.sqrt(np.mean(ferr**2))),
        "force_err_horizon_n": None
        if rec.forecast is None
        else horizon_force_err(rec.forecast, rec.residual, k0),
        "formation_rmse_m": float(formation_rmse(pos, pairs, d_ref, skip=k0)),
        "min_separation_m": float(np.min(pair_distances(pos)[0])),
        "separation_violations": sep["ticks"],
        "separation_violation_events": sep["events"],
        "d_min_m": float(cfg.nmpc.d_min),
        "fallback_ticks": int(np.sum(rec.status != "ok")),
        "residual_failures": int(sum(a.feed.failures for a in rec.agents)),
        "residual_rejected": int(sum(a.feed.rejected for a in rec.agents)),
        "solve_ms_median": float(np.median(solve)),
        "solve_ms_p90": float(np.percentile(solve, 90)),
        "residual_ms_median": float(np.median(np.concatenate([a.feed.ms for a in rec.agents])))
        if any(a.feed.ms for a in rec.agents)
        else 0.0,
    }
    if case.traces:
        dist, _ = pair_distances(pos, pairs)
        out["t"] = rec.t.tolist()
        out["pair_dist_m"] = dist.tolist()
        out["d_ref_m"] = [float(d_ref[i, j]) for i, j in pairs]
    return out


def run_cases(cases: list[Case], jobs: int, desc: str, partial: Path | None = None) -> list[dict[str, Any]]:
    """Run every case (spawned workers when jobs > 1), with a progress bar; results in case order. With
    ``partial``, each result is also appended to that JSON-lines file as it completes (a run cut short keeps
    the trials it finished)."""
    import json

    from tqdm import tqdm

    def done(r: dict[str, Any]) -> dict[str, Any]:
        if partial is not None:
            with open(partial, "a") as f:
                f.write(json.dumps(r) + "\n")
        return r

    if jobs <= 1:
        return [done(run_case(c)) for c in tqdm(cases, desc=desc, unit="run", file=sys.stderr, disable=None)]
    ctx = multiprocessing.get_context("spawn")  # never fork a process that holds torch state
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futs = [pool.submit(run_case, c) for c in cases]
        for f in tqdm(
            as_completed(futs), total=len(futs), desc=desc, unit="run", file=sys.stderr, disable=None
        ):
            done(f.result())
        return [f.result() for f in futs]


def mean_std(values: Sequence[float | None]) -> dict[str, float] | None:
    """Mean, std (ddof 1) and n of the values that are not None (None if there are none)."""
    x = np.asarray([v for v in values if v is not None], dtype=float)
    if x.size == 0:
        return None
    return {
        "mean": float(np.mean(x)),
        "std": float(np.std(x, ddof=1)) if x.size > 1 else 0.0,
        "n": int(x.size),
    }


def group(results: list[dict], keys: Sequence[str], metrics: Sequence[str]) -> list[dict[str, Any]]:
    """Rows of mean ± std over seeds for every combination of ``keys`` (in first-seen order)."""
    rows: dict[tuple, dict[str, Any]] = {}
    for r in results:
        rows.setdefault(tuple(r[k] for k in keys), {k: r[k] for k in keys})
    for key, row in rows.items():
        sel = [r for r in results if tuple(r[k] for k in keys) == key]
        for m in metrics:
            row[m] = mean_std([r[m] for r in sel])
    return list(rows.values())


def fmt(ms: dict[str, float], digits: int = 3) -> str:
    return f"{ms['mean']:.{digits}f} ± {ms['std']:.{digits}f}"


def add_common_arguments(
    p: argparse.ArgumentParser, duration: float, methods: Sequence[str] = tuple(METHODS)
) -> None:
    p.add_argument("--seeds", type=int, default=10, help="trials per setting (default 10, as the paper)")
    p.add_argument(
        "--duration", type=float, default=duration, help=f"simulated seconds per trial (default {duration:g})"
    )
    p.add_argument(
        "--methods",
        default=",".join(methods),
        help=f"comma list from {', '.join(METHODS)} (default: {','.join(methods)})",
    )
    p.add_argument(
        "--ckpt-dir", type=Path, default=None, help="folder with <model>.pt (default: shipped checkpoints)"
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="worker processes (default: cores, max 2)",
    )
    p.add_argument("--json", type=Path, default=None, help="write the results as JSON")
    p.add_argument(
        "--png", type=Path, default=None, help="save the figure here (default: next to --json, or skip)"
    )
    add_html_argument(p)


def add_html_argument(p: argparse.ArgumentParser) -> None:
    """``--html F``: the evaluation's self-contained HTML page (see :func:`write_html`)."""
    p.add_argument(
        "--html",
        type=Path,
        default=None,
        metavar="F",
        help="also write one self-contained HTML page here: the command line, the table(s) of the results, "
        "the figure (embedded), the protocol and the provenance (git revision, date)",
    )


def parse_methods(text: str) -> list[str]:
    methods = [m.strip() for m in text.split(",") if m.strip()]
    if not methods:
        raise SystemExit("--methods: empty list")
    return methods


def save_outputs(args: argparse.Namespace, name: str, plot, data, payload: dict[str, Any]) -> None:
    """``plot(data, png)`` to ``--png`` (default: beside ``--json``, else beside ``--html``, else
    ``eval_<name>.png``), then the JSON, then with ``--html F`` the page of ``payload["rows"]``, the PNG and
    ``payload["protocol"]``."""
    beside = next((f for f in (args.json, getattr(args, "html", None)) if f is not None), None)
    png = args.png or (beside.with_suffix(".png") if beside is not None else Path(f"eval_{name}.png"))
    plot(data, png)
    print(f"wrote {png}")
    write_json(args.json, payload)
    write_html(args, name, payload.get("rows", []), png, payload.get("protocol"), payload.get("machine"))


def command_line(args: argparse.Namespace, name: str) -> str:
    """The command that ran ``swarmrt eval <name>``: ``sys.argv`` when it holds it, else (``main([...])``
    called from Python) rebuilt from the parsed options, defaults included, and marked so."""
    argv = sys.argv[1:]
    if any(argv[i : i + 2] == ["eval", name] for i in range(len(argv))):
        return shlex.join(["swarmrt", *argv])
    words = ["swarmrt", "eval", name]
    for key, value in vars(args).items():
        if key.startswith("_") or key in ("command", "eval", "log_level") or value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        for v in value if isinstance(value, list) else [value]:
            words += [flag] if v is True else [flag, str(v)]
    return shlex.join(words) + "   # rebuilt from the parsed options"


def provenance(machine: dict[str, Any] | None = None) -> dict[str, Any]:
    """Where and when a page was written: ``machine`` (a payload's machine info) if given, else the git
    revision, Python and platform of this process; plus the date (UTC)."""
    from swarmrt.provenance import git_revision

    info = dict(machine) if machine else {"git": git_revision(), "python": sys.version.split()[0],
                                          "platform": platform.platform()}  # fmt: skip
    return {**info, "date (UTC)": datetime.now(UTC).isoformat(timespec="seconds")}


def write_html(
    args: argparse.Namespace,
    name: str,
    tables: list[dict[str, Any]] | dict[str, list[dict[str, Any]]],
    png: Path | None = None,
    protocol: str | None = None,
    machine: dict[str, Any] | None = None,
) -> None:
    """With ``--html F``: write ``tables`` (rows, or ``{name: rows}``), ``png`` and ``protocol`` as one
    self-contained page (:func:`swarmrt.run.html_eval.write_table_html`); nothing without it."""
    if getattr(args, "html", None) is None:
        return
    from swarmrt.run.html_eval import write_table_html

    path = write_table_html(args.html, f"swarmrt eval {name}", command_line(args, name), tables, png,
                            protocol, provenance(machine))  # fmt: skip
    print(f"wrote {path}")


def case_tree(base: dict[str, Any], method: str, ckpt_dir: Path | None) -> dict[str, Any]:
    """A validated RunConfig tree (JSON-ready) of ``base`` with ``method``'s residual model."""
    from swarmrt.config import RunConfig
    from swarmrt.dataset.paper import _merge

    return RunConfig.model_validate(_merge(base, method_tree(method, ckpt_dir))).model_dump(mode="json")


def write_json(path: Path | None, payload: dict[str, Any]) -> None:
    if path is None:
        return
    from swarmrt.fileio import atomic_write_json

    atomic_write_json(path, payload)
    print(f"wrote {path}")


def grouped_bars(ax, rows: list[dict], group_key, metric: str, group_label=str) -> None:
    """Bars of ``metric`` mean ± std per method, grouped by ``group_key(row)`` (first-seen order)."""
    import numpy as np

    methods = list(dict.fromkeys(r["method"] for r in rows))
    groups = list(dict.fromkeys(group_key(r) for r in rows))
    w = 0.8 / len(methods)
    for i, m in enumerate(methods):
        sel = [next(r for r in rows if r["method"] == m and group_key(r) == g) for g in groups]
        x = np.arange(len(groups)) + (i - (len(methods) - 1) / 2) * w
        ax.bar(
            x, [r[metric]["mean"] for r in sel], w, yerr=[r[metric]["std"] for r in sel], label=m, capsize=2
        )
    ax.set_xticks(np.arange(len(groups)), [group_label(g) for g in groups])
    ax.grid(axis="y", alpha=0.3)
