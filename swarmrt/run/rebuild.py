"""``swarmrt report RUN_DIR [--html]``: rebuild ``metrics.json`` and the plots of a run folder from its ``ticks.csv``
and ``config.yaml`` (the launcher writes both), e.g. after the supervisor or the launcher was killed.

What the supervisor checkpointed last (its ``metrics.json``: the agents' final reports, link counters, the
sim's section, liveliness events) is kept; the formation, tracking and separation metrics, tick counts,
``status`` and ``verdict`` are recomputed from every row of ``ticks.csv`` (a half-written last line is
dropped). A checkpoint that still says ``running`` while its supervisor process is gone becomes
``aborted``. The command prints what it rebuilt and what is missing (ticks, final reports, the end of the
run), and exits 0 when it could rebuild, 2 when the folder has no ``ticks.csv`` or ``config.yaml``.
``--html`` also writes ``report.html`` (:mod:`swarmrt.run.html_report`).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarmrt.config import ConfigError, load_config
from swarmrt.run.report import assemble, formation_metrics, gaps, judge
from swarmrt.run.runlog import METRICS_JSON, TICKS_CSV, read_ticks_csv, write_run_folder

log = logging.getLogger(__name__)
CONFIG_YAML = "config.yaml"


@dataclass
class Rebuilt:
    """``metrics`` as written; ``missing`` one line per thing the run lacks; ``notes`` what was done."""

    metrics: dict
    missing: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _alive(pid: object) -> bool:
    """Whether ``pid`` is a live supervisor process (its cmdline names the supervisor module)."""
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False
    return b"swarmrt.run.supervisor" in cmd


def rebuild(run_dir: Path, plots: bool = True) -> Rebuilt:
    """Recompute ``run_dir/metrics.json`` (and the plots unless ``plots=False``) from ``ticks.csv``;
    FileNotFoundError / ConfigError / ValueError when the folder cannot be read."""
    run_dir = Path(run_dir)
    for name in (TICKS_CSV, CONFIG_YAML):
        if not (run_dir / name).is_file():
            raise FileNotFoundError(f"{run_dir}: no {name}, nothing to rebuild from")
    cfg = load_config(run_dir / CONFIG_YAML)
    ticks = read_ticks_csv(run_dir / TICKS_CSV, partial=True)
    scenario = cfg.build_scenario()
    M, K, dt = scenario.n_uav, cfg.steps, cfg.nmpc.dt
    if ticks.pos.shape[1] != M:
        raise ValueError(f"{run_dir / TICKS_CSV} has {ticks.pos.shape[1]} UAVs, config.yaml {M}")
    notes = [f"read {ticks.t.size} rows of {TICKS_CSV}"]
    if ticks.dropped_rows:
        notes.append(f"dropped {ticks.dropped_rows} half-written row(s) at its end")
    try:
        old = json.loads((run_dir / METRICS_JSON).read_text())
        old = old if isinstance(old, dict) else {}
    except (OSError, ValueError):
        old = {}
        notes.append(f"no readable {METRICS_JSON}: per-UAV reports, links and processes unknown")
    ok = np.all(np.isfinite(ticks.pos), axis=(1, 2))
    t, pos, ref = ticks.t[ok], ticks.pos[ok], ticks.ref[ok]
    d_ref = scenario.reference.d_ref()
    form = formation_metrics(t, pos, ref, d_ref, dt)
    status = old.get("status", "aborted")
    if status == "running":
        sup = [p.get("pid") for p in old.get("processes", []) if p.get("role") == "supervisor"]
        if not any(_alive(p) for p in sup):
            status = "aborted"
            notes.append("the checkpoint said 'running' but its supervisor is gone: status aborted")
        else:
            notes.append("its supervisor is still running: status stays 'running'")
    base = assemble(form, cfg.nmpc.d_min, {}, old.get("processes", []), float(ok.sum()) * dt, 0.0)
    m = {**base, **{k: v for k, v in old.items() if k not in _RECOMPUTED}}
    per_track = form["per_uav_tracking"]
    for uav, per in m.get("per_uav", {}).items():
        if isinstance(per, dict):
            per["tracking_rmse_m"] = per_track[int(uav)] if int(uav) < len(per_track) else None
    some = np.isfinite(ticks.pos).any(axis=(1, 2))
    m.update(
        ticks_recorded=int(ok.sum()),
        ticks_expected=K,
        ticks_partial=int(np.sum(some & ~ok)),
        clock=cfg.clock,
        status=status,
        rebuilt_from=TICKS_CSV,
        last_tick_t_s=float(t[-1]) if t.size else None,
    )
    judge(m, cfg)
    missing = gaps(m, n_uav=M, expected_ticks=K)
    written = write_run_folder(
        run_dir,
        t=t,
        pos=pos,
        ref=ref,
        pairs=None,
        d_ref=d_ref,
        metrics=m,
        d_min=cfg.nmpc.d_min,
        plots=plots and bool(t.size),
        ticks=False,
    )
    notes.append(f"wrote {', '.join(sorted(n for n in written if n != TICKS_CSV))}")
    if not t.size:
        missing.append("no complete tick: no plots")
    return Rebuilt(m, missing, notes)


# recomputed from ticks.csv; every other key of the checkpoint (the agents' reports, links, processes, the
# sim's section, liveliness events, ...) is kept as the supervisor last wrote it
_RECOMPUTED = (
    "formation_rmse_m", "tracking_rmse_m", "min_separation_m", "d_min_m", "min_separation_pair",
    "min_separation_t_s", "sim_time_s", "metrics_protocol",
)  # fmt: skip


def add_report_parser(sub) -> None:
    p = sub.add_parser(
        "report",
        help="rebuild metrics.json and the plots of a (partial) run folder from its ticks.csv",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run_dir", type=Path, help="run folder (with ticks.csv and config.yaml)")
    p.add_argument("--no-plots", action="store_true", help="metrics.json only")
    p.add_argument("--html", action="store_true",
                   help="also write RUN_DIR/report.html: one self-contained page (verdict, tables, plots, events)")  # fmt: skip
    p.set_defaults(func=_cmd_report)


def _cmd_report(args: argparse.Namespace) -> int:
    try:
        r = rebuild(args.run_dir, plots=not args.no_plots)
    except (FileNotFoundError, ConfigError, ValueError) as exc:
        print(f"swarmrt report: {exc}", file=sys.stderr)
        return 2
    m = r.metrics
    for n in r.notes:
        print(f"swarmrt report: {n}")
    last = m.get("last_tick_t_s")
    print(
        f"swarmrt report: {m['ticks_recorded']}/{m['ticks_expected']} ticks"
        f"{f' (last at t={last:.2f} s)' if last is not None else ''}, status {m['status']}"
    )
    for line in r.missing:
        print(f"swarmrt report: missing: {line}")
    print(f"swarmrt report: verdict {m['verdict']}: {m['verdict_reason']}")
    print(f"swarmrt report: {os.fspath(args.run_dir / METRICS_JSON)}")
    if args.html:
        from swarmrt.run.html_report import write_html_report  # matplotlib and mcap only for the page

        print(f"swarmrt report: {os.fspath(write_html_report(args.run_dir))}")
    return 0
