"""``metrics.json`` of a run, built the same way from the supervisor and from the in-process runner.

Tracking and formation RMSE skip the first ``skip_s`` = 1 s (take-off transients of the controllers);
minimum separation counts every tick. Link counters are UAV->UAV plan links as seen by the receiver:
``sent`` from sequence numbers, ``dropped_injected`` by the emulator, ``lost_real`` by the transport;
``latency_ms`` is the emulated one-way delay from the plan's stamp to its release (the tick granularity
of lockstep included), not the transport latency (see ``swarmrt bench bus`` for that).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarmrt.metrics import run_metrics, summarize

SKIP_S = 1.0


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
) -> dict:
    """Full metrics.json. ``reports`` maps uav -> AgentReport-like object (attributes as in bus_schemas)."""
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
            "decode_errors": r.decode_errors,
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
            }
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
        "metrics_protocol": __doc__.strip(),
    }
    out.update(extra or {})
    return out


def tick_summary(samples) -> dict:
    s = summarize(samples)
    return {"median": s["median"], "p99": s["p99"]}
