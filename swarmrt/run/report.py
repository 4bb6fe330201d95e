"""``metrics.json`` of a run, built the same way from the supervisor and from the in-process runner.

Tracking and formation RMSE skip the first ``skip_s`` = 1 s (take-off transients of the controllers);
minimum separation counts every tick. Link counters are UAV->UAV plan links as seen by the receiver:
``sent`` from sequence numbers, ``dropped_injected`` by the emulator, ``lost_real`` by the transport;
``latency_ms`` is the emulated one-way delay from the plan's stamp to its release (the tick granularity
of lockstep included), not the transport latency. ``real_latency_ms`` is the transport's, measured on every
plan of a run over the bus (the receiver's wall clock when zenoh handed the sample over minus the sender's
``header.wall``; with ``clock_corrected`` the supervisor added the two hosts' measured clock offsets,
``clock_correction_ms`` with its error bound ``clock_error_ms``, and kept ``raw_median`` / ``raw_p99``,
:func:`swarmrt.timesync.correct_link_latency`); null in the in-process runner.
``real_loss_frac`` = ``lost_real`` / ``sent``: what the network and zenoh lost, the emulated drops apart.

``status``: ``running`` (a checkpoint written during the run), ``complete`` (the sim announced the end)
or ``aborted`` (stopped, or the sim lost, before that). ``verdict`` (:func:`verdict`): ``safety_violation``
(minimum separation below nmpc.d_min), ``incomplete`` (not complete, ticks or final reports missing),
``degraded`` (formation RMSE above supervisor.degraded_formation_rmse_m) or ``ok``, in that order of
precedence, with a one-line ``verdict_reason``.

``sim`` (from the sim's final :class:`bus_schemas.SimReport`, None if it never came): totals over the swarm
(``held`` and ``failsafe_ticks`` in UAV-ticks, ``failsafe_entries``, ``failsafe_time_s``, commands ``clamped``
to the vehicle limits and ``rejected``, ``decode_errors`` of commands at the sim, realtime commands
``commands_skipped`` (superseded by a newer one before use) and ``overwritten`` (lost to a full ring), report
``parts`` received of ``parts_expected``) and ``sim.per_uav[i]`` = ``{failsafe: {entries, releases, time_s, worst_drift_m},
commands: {held, clamped, rejected}}`` for EVERY UAV, its agent alive or not. ``per_uav[i]`` (only UAVs whose
agent sent its final report) carries the same ``failsafe`` and ``commands``, and the agent's newest-first
reading (``states_skipped``, ``bus_overwritten``) and ``vehicle_lost`` (``events``, ``time_s``, ``setpoints_sent``
while lost).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmrt.metrics import run_metrics, summarize

SKIP_S = 1.0
STATUSES = ("running", "complete", "aborted")
EXIT_CODES = {"ok": 0, "degraded": 0, "safety_violation": 3, "incomplete": 4}
"""``swarmrt run``'s exit code for each verdict (1: a child process failed, 2: bad config, 130: interrupted)."""


def formation_metrics(t: np.ndarray, pos: np.ndarray, ref: np.ndarray, d_ref: np.ndarray, dt: float) -> dict:
    """pos/ref (K, M, 3); d_ref (M, M). :func:`swarmrt.metrics.run_metrics` under metrics.json's key names."""
    m = run_metrics(pos, ref, d_ref, skip=int(round(SKIP_S / dt)))
    pair, tick = m["min_separation_pair"], m["min_separation_tick"]
    return {
        "formation_rmse_m": m["formation_rmse"],
        "tracking_rmse_m": m["tracking_rmse"],
        "min_separation_m": m["min_separation"],
        "min_separation_pair": list(pair) if pair is not None else None,
        "min_separation_t_s": float(t[tick]) if tick is not None else None,
        "per_uav_tracking": [float(x) for x in m["tracking_rmse_per_uav"]],
        "skip_s": SKIP_S,
    }


def assemble(
    form: dict,
    d_min: float,
    reports: dict[int, Any],
    processes: list[dict],
    sim_time_s: float,
    wall_time_s: float,
    decode_errors_supervisor: int = 0,
    extra: dict | None = None,
    sim_report: Any = None,
) -> dict:
    """Full metrics.json. ``reports`` maps uav -> AgentReport-like object (attributes as in bus_schemas);
    ``sim_report``: the sim's SimReport, or a list of its parts, or None (see the module docstring)."""
    per_uav, links = {}, {}
    ticks = misses = decode = 0
    for uav in sorted(reports):
        r = reports[uav]
        per_uav[str(uav)] = {
            "tracking_rmse_m": form["per_uav_tracking"][uav] if uav < len(form["per_uav_tracking"]) else None,
            "tick_ms": {"median": r.tick_ms_median, "p99": r.tick_ms_p99, "max": r.tick_ms_max},
            "tick_cpu_ms": {"median": r.tick_cpu_ms_median, "p99": r.tick_cpu_ms_p99},
            "step_cpu_ms": {"median": r.step_cpu_ms_median, "p99": r.step_cpu_ms_p99},
            "solve_ms": {"median": r.solve_ms_median, "p99": r.solve_ms_p99},
            "deadline_misses": r.deadline_misses,
            "solver_failures": r.solver_failures,
            "stale_neighbour_ticks": r.stale_neighbour_ticks,
            "rejected_plans": r.rejected_plans,
            "never_heard": list(getattr(r, "never_heard", [])),
            "unheard_neighbour_ticks": getattr(r, "unheard_neighbour_ticks", 0),
            "plans_other_epoch": getattr(r, "plans_other_epoch", 0),
            "plans_implausible": getattr(r, "plans_implausible", 0),
            "neighbour_restarts": getattr(r, "neighbour_restarts", 0),
            "decode_errors": r.decode_errors,
            "states_skipped": getattr(r, "states_skipped", 0),
            "bus_overwritten": getattr(r, "bus_overwritten", 0),
            "vehicle_lost": {
                "events": getattr(r, "vehicle_lost_events", 0),
                "time_s": getattr(r, "vehicle_lost_s", 0.0),
                "setpoints_sent": getattr(r, "setpoints_while_lost", 0),
                "rejoin_holds": getattr(r, "rejoin_holds", 0),
            },
            "ticks": r.ticks,
            "torch_loaded": r.torch_loaded,
            "residual": {
                "model": getattr(r, "residual_model", "zero"),
                "ms": {
                    "median": getattr(r, "residual_ms_median", None),
                    "p99": getattr(r, "residual_ms_p99", None),
                },
                "failures": getattr(r, "residual_failures", 0),
                "rejected": getattr(r, "residual_rejected", 0),
            },
            "peak_rss_mb": r.peak_rss_mb,
        }
        ticks += r.ticks
        misses += r.deadline_misses
        decode += r.decode_errors
        for lk in r.links:
            links[f"{lk.src}->{lk.dst}"] = {
                "sent": lk.sent,
                "received": lk.received,
                "delivered": lk.delivered,
                "dropped_injected": lk.dropped_injected,
                "lost_real": lk.lost_real,
                "injected_loss_frac": lk.dropped_injected / lk.received if lk.received else None,
                "latency_ms": {"median": lk.latency_ms_median, "p99": lk.latency_ms_p99},
                "real_loss_frac": lk.lost_real / lk.sent if lk.sent else None,
                "real_latency_ms": {
                    "median": getattr(lk, "real_latency_ms_median", None),
                    "p99": getattr(lk, "real_latency_ms_p99", None),
                    "clock_corrected": False,
                    "clock_correction_ms": None,
                },
            }
    sim = sim_section(sim_report)
    for uav, entry in per_uav.items():
        entry.update((sim["per_uav"].get(uav) or {}) if sim else {})
    out = {
        "formation_rmse_m": form["formation_rmse_m"],
        "tracking_rmse_m": form["tracking_rmse_m"],
        "min_separation_m": form["min_separation_m"],
        "d_min_m": d_min,
        "min_separation_pair": form["min_separation_pair"],
        "min_separation_t_s": form["min_separation_t_s"],
        "per_uav": per_uav,
        "links": links,
        "decode_errors": decode + decode_errors_supervisor,
        "deadline_miss_rate": misses / ticks if ticks else None,
        "processes": processes,
        "sim_time_s": sim_time_s,
        "wall_time_s": wall_time_s,
        "sim": sim,
        "metrics_protocol": __doc__.strip(),
    }
    out.update(extra or {})
    return out


def sim_section(sim_report: Any) -> dict | None:
    """metrics.json's ``sim`` from a SimReport-like object or a list of its parts (None: None)."""
    parts = sim_report if isinstance(sim_report, (list, tuple)) else [sim_report] if sim_report else []
    if not parts:
        return None
    per_uav: dict[str, dict] = {}
    for p in parts:
        for u in p.uavs:
            per_uav[str(u.uav)] = {
                "failsafe": {
                    "entries": u.failsafe_entries,
                    "releases": u.failsafe_releases,
                    "time_s": u.failsafe_time_s,
                    "worst_drift_m": u.failsafe_worst_drift_m,
                },
                "commands": {"held": u.held, "clamped": u.clamped, "rejected": u.rejected},
            }
    last = parts[-1]
    fs = [v["failsafe"] for v in per_uav.values()]
    return {
        "ticks": last.ticks,
        "held": last.held,
        "failsafe_ticks": last.failsafe_ticks,
        "failsafe_entries": sum(f["entries"] for f in fs),
        "failsafe_time_s": float(sum(f["time_s"] for f in fs)),
        "failsafe_worst_drift_m": max((f["worst_drift_m"] for f in fs), default=0.0),
        "clamped": last.clamped,
        "rejected": last.rejected,
        "decode_errors": last.decode_errors,
        "commands_skipped": getattr(last, "commands_skipped", 0),
        "overwritten": getattr(last, "overwritten", 0),
        "parts": len({p.part for p in parts}),
        "parts_expected": last.parts,
        "per_uav": dict(sorted(per_uav.items(), key=lambda kv: int(kv[0]))),
    }


def tick_summary(samples) -> dict:
    s = summarize(samples)
    return {"median": s["median"], "p99": s["p99"]}


def _num(x) -> float | None:
    return float(x) if isinstance(x, (int, float)) and np.isfinite(x) else None


def gaps(m: dict, *, n_uav: int, expected_ticks: int) -> list[str]:
    """What a metrics.json dict ``m`` lacks to be a whole run (empty: nothing): not ``complete``, ticks
    missing (``ticks_recorded`` below ``expected_ticks``), UAVs without a final report (not in ``per_uav``)."""
    out = []
    status = m.get("status", "complete")
    if status != "complete":
        out.append("the run is still going" if status == "running" else "the run was aborted before its end")
    got = int(m.get("ticks_recorded") or 0)
    if got < expected_ticks:
        out.append(f"{expected_ticks - got} of {expected_ticks} ticks missing")
    missing = sorted(set(range(n_uav)) - {int(u) for u in m.get("per_uav", {})})
    if missing:
        out.append(f"no final report from UAV(s) {', '.join(map(str, missing))}")
    return out


def verdict(
    m: dict, *, d_min: float, degraded_rmse_m: float, n_uav: int, expected_ticks: int
) -> tuple[str, str]:
    """``(verdict, one-line reason)`` of a metrics.json dict ``m`` (its ``status``, ``ticks_recorded``,
    ``per_uav``, ``min_separation_*`` and ``formation_rmse_m``); see the module docstring."""
    missing = gaps(m, n_uav=n_uav, expected_ticks=expected_ticks)
    sep, rmse = _num(m.get("min_separation_m")), _num(m.get("formation_rmse_m"))
    if sep is not None and sep < d_min:
        pair, at = m.get("min_separation_pair"), _num(m.get("min_separation_t_s"))
        where = [f"UAVs {pair[0]}-{pair[1]}"] if pair else []
        where += [f"t={at:.2f} s"] if at is not None else []
        reason = f"min separation {sep:.3f} m is below d_min {d_min:g} m"
        reason += f" ({' at '.join(where)})" if where else ""
        return "safety_violation", reason + (f"; also incomplete: {'; '.join(missing)}" if missing else "")
    if missing:
        return "incomplete", "; ".join(missing)
    if rmse is not None and rmse > degraded_rmse_m:
        return "degraded", f"formation RMSE {rmse:.3f} m is above {degraded_rmse_m:g} m"
    sep_txt = f"min separation {sep:.3f} m >= d_min {d_min:g} m" if sep is not None else "no pair to separate"
    if rmse is None:
        return "ok", f"{sep_txt}; formation RMSE not computed (run not longer than the {SKIP_S:g} s warm-up)"
    return "ok", f"{sep_txt}, formation RMSE {rmse:.3f} m <= {degraded_rmse_m:g} m"


def judge(m: dict, cfg) -> dict:
    """``m`` with ``verdict`` and ``verdict_reason`` set from the run config ``cfg`` (a RunConfig)."""
    v, why = verdict(
        m,
        d_min=cfg.nmpc.d_min,
        degraded_rmse_m=cfg.supervisor.degraded_formation_rmse_m,
        n_uav=cfg.n_uav,
        expected_ticks=cfg.steps,
    )
    m["verdict"], m["verdict_reason"] = v, why
    return m
