"""``swarmrt report RUN_DIR --html``: one self-contained ``RUN_DIR/report.html`` (no script, no network).

Sections: the verdict (coloured) and the run's summary; the per-UAV table (tracking RMSE, tick and solve
times [ms], deadline misses, solver failures, failsafe entries and time, vehicle lost); the links table
(``metrics.json`` ``links``); the plots as base64 PNGs (3-D trajectories, pair distances, tracking error,
and, from ``run.mcap``, link loss and latency over time, see :mod:`swarmrt.run.html_links`); the events
(liveliness, the recording's log lines: mode changes, failsafes, e-stops, vehicle lost); the config.
Reads ``metrics.json``, ``ticks.csv`` and ``config.yaml`` (and ``run.mcap`` when there is one); written
atomically.
"""

from __future__ import annotations

import html
import json
import tempfile
from pathlib import Path

import numpy as np

from swarmrt.config import load_config
from swarmrt.fileio import atomic_write_text
from swarmrt.run.html_links import plot_links, read_link_series
from swarmrt.run.html_page import badge, page
from swarmrt.run.html_page import fmt as _f
from swarmrt.run.html_page import img as _img
from swarmrt.run.html_page import table as _table
from swarmrt.run.mcaplog import RUN_MCAP, mcap_files
from swarmrt.run.runlog import METRICS_JSON, TICKS_CSV, read_ticks_csv

REPORT_HTML = "report.html"
VERDICT_COLOURS = {
    "ok": "#1b7f3b",
    "degraded": "#b7791f",
    "incomplete": "#6b7280",
    "safety_violation": "#b91c1c",
}


def _get(d, *path):
    for p in path:
        d = d.get(p) if isinstance(d, dict) else None
    return d


def _per_uav(m: dict) -> str:
    head = ["UAV", "tracking RMSE [m]", "tick median [ms]", "tick p99 [ms]", "solve median [ms]",
            "solve p99 [ms]", "deadline misses", "solver failures", "failsafe entries", "failsafe [s]",
            "vehicle lost", "stale neighbour ticks"]  # fmt: skip
    rows = []
    for uav, u in sorted(m.get("per_uav", {}).items(), key=lambda kv: int(kv[0])):
        rows.append([f"uav{uav}", _f(u.get("tracking_rmse_m")), _f(_get(u, "tick_ms", "median"), ".2f"),
                     _f(_get(u, "tick_ms", "p99"), ".2f"), _f(_get(u, "solve_ms", "median"), ".2f"),
                     _f(_get(u, "solve_ms", "p99"), ".2f"), _f(u.get("deadline_misses"), "d"),
                     _f(u.get("solver_failures"), "d"), _f(_get(u, "failsafe", "entries"), "d"),
                     _f(_get(u, "failsafe", "time_s"), ".2f"), _f(_get(u, "vehicle_lost", "events"), "d"),
                     _f(u.get("stale_neighbour_ticks"), "d")])  # fmt: skip
    return _table(head, rows) if rows else "<p>No agent's final report arrived.</p>"


def _links(m: dict) -> str:
    head = ["link", "sent", "received", "delivered", "dropped (injected)", "lost (real)", "loss [%]",
            "latency median [ms]", "latency p99 [ms]", "real latency median [ms]", "real latency p99 [ms]"]  # fmt: skip
    rows = [[html.escape(k), _f(v.get("sent"), "d"), _f(v.get("received"), "d"), _f(v.get("delivered"), "d"),
             _f(v.get("dropped_injected"), "d"), _f(v.get("lost_real"), "d"),
             _f(100 * v["injected_loss_frac"] if v.get("injected_loss_frac") is not None else None, ".1f"),
             _f(_get(v, "latency_ms", "median"), ".1f"), _f(_get(v, "latency_ms", "p99"), ".1f"),
             _f(_get(v, "real_latency_ms", "median"), ".2f"), _f(_get(v, "real_latency_ms", "p99"), ".2f")]
            for k, v in sorted(m.get("links", {}).items())]  # fmt: skip
    return _table(head, rows) if rows else "<p>No link reports.</p>"


def _events(m: dict, logs: list[tuple[float, str, str, str]]) -> str:
    rows = [(e.get("t_s"), "info" if e.get("event") == "up" else "warning", e.get("who", "?"),
             f"{e.get('who')} {e.get('event')} (liveliness)") for e in m.get("liveliness_events", [])]  # fmt: skip
    rows += [(t, lvl, name, msg) for t, lvl, name, msg in logs if not msg.endswith((" up", " gone", " back"))]
    for uav, u in sorted((_get(m, "sim", "per_uav") or {}).items(), key=lambda kv: int(kv[0])):
        fs = u.get("failsafe", {})
        if fs.get("entries"):
            rows.append((None, "warning", "sim", f"uav{uav} failsafe: {fs['entries']} entries, "
                         f"{fs.get('time_s', 0):.2f} s in hold, worst drift {fs.get('worst_drift_m', 0):.3f} m"))  # fmt: skip
    for gap in m.get("tick_gaps", []):
        rows.append((gap[0], "warning", "supervisor", f"no state from t={gap[0]:.2f} to {gap[1]:.2f} s"))
    rows.sort(key=lambda r: -1.0 if r[0] is None else r[0])
    cells = [[_f(t, ".2f"), f'<span class="{lvl}">{lvl}</span>', html.escape(n), html.escape(msg)]
             for t, lvl, n, msg in rows]  # fmt: skip
    return _table(["t [s]", "level", "source", "event"], cells, left=4) if cells else "<p>No events.</p>"


def _plots(run_dir: Path, m: dict) -> tuple[str, list]:
    """The figures as HTML (made afresh from ``ticks.csv``) and the log lines of ``run.mcap``."""
    from swarmrt import plots

    cfg = load_config(run_dir / "config.yaml")
    ticks = read_ticks_csv(run_dir / TICKS_CSV, partial=True)
    ok = np.all(np.isfinite(ticks.pos), axis=(1, 2))
    t, pos, ref = ticks.t[ok], ticks.pos[ok], ticks.ref[ok]
    d_ref = cfg.build_scenario().reference.d_ref()
    parts, logs = [], []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        if t.size:
            plots.plot_trajectories_3d(pos, ref, d / "3d.png")
            plots.plot_distances(t, pos, None, d_ref, cfg.nmpc.d_min, d / "dist.png")
            plots.plot_tracking(t, pos, ref, d / "track.png")
            parts += [_img(d / "3d.png", "3-D trajectories (solid) and references (dotted), world ENU [m]"),
                      _img(d / "dist.png", "pair distances [m] with d_ref (dashed) and d_min (red)"),
                      _img(d / "track.png", "tracking error per UAV [m]")]  # fmt: skip
        else:
            parts.append("<p>No complete tick: no trajectory plots.</p>")
        if recordings := mcap_files(run_dir):
            series = read_link_series(recordings)
            logs = series.logs
            plot_links(series, d / "links.png")
            parts.append(_img(d / "links.png", "link loss per heartbeat and state-to-plan latency over time"))
        else:
            parts.append(f"<p>No {RUN_MCAP} (recorded with --no-mcap?): no link plots over time.</p>")
    return "".join(parts), logs


def write_html_report(run_dir: Path) -> Path:
    """Write ``run_dir/report.html`` (module docstring) and return its path; FileNotFoundError without
    ``metrics.json``, ``ticks.csv`` or ``config.yaml``."""
    run_dir = Path(run_dir)
    m = json.loads((run_dir / METRICS_JSON).read_text())
    figures, logs = _plots(run_dir, m)
    verdict = str(m.get("verdict", "?"))
    colour = VERDICT_COLOURS.get(verdict, "#374151")
    summary = _table(["", "value"], [[html.escape(k), v] for k, v in [
        ("status", _f(m.get("status"))), ("ticks", f"{_f(m.get('ticks_recorded'), 'd')} / {_f(m.get('ticks_expected'), 'd')}"),
        ("formation RMSE [m]", _f(m.get("formation_rmse_m"), ".4f")), ("tracking RMSE [m]", _f(m.get("tracking_rmse_m"), ".4f")),
        ("min separation [m]", f"{_f(m.get('min_separation_m'))} (d_min {_f(m.get('d_min_m'), 'g')})"),
        ("deadline miss rate [%]", _f(100 * m["deadline_miss_rate"] if m.get("deadline_miss_rate") is not None else None, ".2f")),
        ("sim / wall time [s]", f"{_f(m.get('sim_time_s'), '.1f')} / {_f(m.get('wall_time_s'), '.1f')}"),
        ("clock", _f(m.get("clock"))), ("decode errors", _f(m.get("decode_errors"), "d")),
    ]])  # fmt: skip
    config = (run_dir / "config.yaml").read_text()
    name = html.escape(run_dir.name)
    body = (
        f"<p>{badge(verdict, colour)} {html.escape(str(m.get('verdict_reason', '')))}</p>{summary}"
        f'<h2>Per UAV</h2>{_per_uav(m)}<h2>Links</h2>{_links(m)}<h2>Plots</h2><div id="plots">{figures}</div>'
        f"<h2>Events</h2>{_events(m, logs)}<h2>Config</h2><pre>{html.escape(config)}</pre>"
    )
    return atomic_write_text(
        run_dir / REPORT_HTML, page(f"swarmrt run {run_dir.name}", f"swarmrt run <code>{name}</code>", body)
    )
