"""``swarmrt bench swarm``: lockstep runs with M UAVs as real OS processes: per-agent tick cost and memory.

Protocol. For each M in ``--sizes`` one ``swarmrt run`` (:class:`swarmrt.run.launch.Launcher`): the sim, M
agent processes and the supervisor over zenoh on loopback, lockstep clock, scenario ``grid-hover``
(``n_uav`` = M, d_ref 1.2 m, hover at 2 m), default (moderate) disturbances, no link faults, the default
DNMPC (GN-RTI + HPIPM, N = 16). Each agent keeps its K = ``--neighbours`` nearest UAVs in the layout
(K = min(K, M-1)), so a tick's work depends on K, not on M. Generous wall-time limits
(``sim.lockstep_timeout_s`` = ``agent.plan_wait_s`` = 5 s, ``sim.startup_timeout_s`` = 120 s) keep the
lockstep exact on a slow machine. Each run's folder is kept (``--out DIR/size-M``: logs, metrics.json).

Figures per size, from the run's metrics.json. Tick = wall-clock ``perf_counter`` around
``DroneAgent.tick`` (neighbour alignment + NMPC step + message build), solve = the solver call alone,
tick CPU = ``time.thread_time`` of the agent's thread over the same tick (what the tick costs, whatever
else competes for the cores). metrics.json holds per-agent percentiles only, not the ticks, so
``median`` is the median over agents of the per-agent medians and ``p99`` the largest per-agent p99 (an
upper bound of the pooled p99). ``sim_over_wall`` = ``sim_time_s / wall_time_s``, the supervisor's wall
clock from tick 0 to the last tick. Peak RSS is ``ru_maxrss`` of each agent.

Baseline in the same run: per size, the same config (scenario, M, N, K, seed) also runs in-process
(:func:`swarmrt.run.inprocess.run_inprocess`, one process, no bus) and ``controller_step_cpu_ms`` is the
thread CPU time of the bare ``NmpcController.step`` calls there (every agent, every tick after the first
second); ``tick_over_controller`` = the process agents' tick CPU median over its median, i.e. what the agent
adds around the solver call (neighbour plans, reference, residual, messages). ``*_cold``: the same in-process
baseline, 60 ticks with a 5 ms sleep before each agent's tick: the back-to-back runner keeps its caches warm,
an agent process waking for each tick does not. ``agent_step_cpu_ms`` is the
same ``step`` call's CPU time inside the agent processes: the gap between it and the in-process figure is
what sharing 2 cores with 2M + 2 other threads costs the same code (cold caches after every switch).

Caveat: with more processes than cores (M = 30 means 32 processes on a 2-core machine) every process
waits for a core, so the wall-clock tick times grow with M through CPU contention alone (a tick that is
preempted mid-way is counted in full); the tick CPU time is the fair figure for "cost per agent". Each row records the 1-min load average
before and after its run: other work on the machine inflates every wall-clock figure too.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarmrt.bench import machine_info

SCENARIO = "grid-hover"
LOCKSTEP_TIMEOUT_S = 5.0
STARTUP_TIMEOUT_S = 120.0
FINAL_TIMEOUT_S = 30.0
COMPARE = (10, 30)  # the sizes whose per-agent tick cost is compared
COLD_IDLE_S = 0.005  # the cold baseline sleeps this long before each tick (an agent waits ~50 ms in lockstep)


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a comma list of integers, got {text!r}") from None
    if not sizes or any(m < 2 for m in sizes):
        raise argparse.ArgumentTypeError(f"sizes must be integers >= 2, got {text!r}")
    return sizes


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 1 min on the 2-core machine for --sizes 3,10,30 (33 s of runs in "
        "docs/bench/swarm.json, plus start-up). Progress bar on stderr when it is a terminal."
    )
    p.add_argument(
        "--sizes", type=_sizes, default=[3, 10, 30], help="comma list of swarm sizes (default 3,10,30)"
    )
    p.add_argument("--json", type=Path, default=None, help="write results to this JSON file")
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    p.add_argument("--neighbours", type=int, default=6, help="nearest neighbours per agent, K (default 6)")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="keep the run folders under DIR/size-M (default runs/<time>-bench-swarm)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="extra config override for every run, e.g. --set nmpc.horizon=8 (repeatable)",
    )


def size_overrides(m: int, args: argparse.Namespace) -> list[str]:
    """``--set``-style overrides of the run with ``m`` UAVs (protocol in the module docstring)."""
    return [
        "clock=lockstep",
        f"duration_s={args.duration:g}",
        f"scenario.name={SCENARIO}",
        f"scenario.params.n_uav={m}",
        f"agent.max_neighbours={args.neighbours}",
        f"sim.lockstep_timeout_s={LOCKSTEP_TIMEOUT_S:g}",
        f"agent.plan_wait_s={LOCKSTEP_TIMEOUT_S:g}",
        f"sim.startup_timeout_s={STARTUP_TIMEOUT_S:g}",
        f"supervisor.final_timeout_s={FINAL_TIMEOUT_S:g}",
        *args.set,
    ]


def _stats(values: list[float]) -> tuple[float | None, float | None]:
    v = [float(x) for x in values if x is not None]
    return (float(np.mean(v)), float(np.max(v))) if v else (None, None)


def build_row(metrics: dict, uavs: int, neighbours: int, observed: dict | None = None) -> dict:
    """One size's JSON row from a run's ``metrics.json`` dict (pure).

    ``neighbours`` is the requested K; the row's ``neighbours`` is min(K, M-1), checked against the
    plan links of metrics.json. ``observed`` (optional) holds ``pids``: role -> list of pids the bench
    started, checked against the ones the processes reported.
    """
    observed = observed or {}
    per = metrics.get("per_uav", {})
    agents = [per[k] for k in sorted(per, key=int)]
    med = [a["tick_ms"]["median"] for a in agents if a["tick_ms"]["median"] is not None]
    p99 = [a["tick_ms"]["p99"] for a in agents if a["tick_ms"]["p99"] is not None]
    mx = [a["tick_ms"]["max"] for a in agents if a["tick_ms"].get("max") is not None]
    smed = [a["solve_ms"]["median"] for a in agents if a["solve_ms"]["median"] is not None]
    sp99 = [a["solve_ms"]["p99"] for a in agents if a["solve_ms"]["p99"] is not None]
    rss_mean, rss_max = _stats([a.get("peak_rss_mb") for a in agents])
    ticks = [int(a.get("ticks") or 0) for a in agents]

    links: dict[int, int] = {}
    for name in metrics.get("links", {}):
        dst = int(name.split("->")[1])
        links[dst] = links.get(dst, 0) + 1
    k_expected = min(neighbours, uavs - 1)
    link_counts = [links.get(i, 0) for i in range(uavs)]

    procs = metrics.get("processes", [])
    roles = {r: [p for p in procs if p.get("role") == r] for r in ("agent", "sim", "supervisor")}
    pids = [p.get("pid") for p in procs]
    problems = []
    if len(roles["agent"]) != uavs:
        problems.append(f"{len(roles['agent'])} agent processes reported, expected {uavs}")
    if {p.get("id") for p in roles["agent"]} != set(range(uavs)):
        problems.append("agent ids are not 0..M-1")
    if len(roles["sim"]) != 1 or len(roles["supervisor"]) != 1:
        problems.append(
            f"{len(roles['sim'])} sim and {len(roles['supervisor'])} supervisor processes reported"
        )
    if len(set(pids)) != len(pids) or None in pids:
        problems.append("pids are not distinct")
    started = observed.get("pids")
    if started is not None:
        for role, want in started.items():
            got = sorted(p.get("pid") for p in roles.get(role, []))
            if got != sorted(want):
                problems.append(f"{role} pids {got} differ from the launched ones {sorted(want)}")
    if len(agents) != uavs:
        problems.append(f"{len(agents)} agent reports in per_uav, expected {uavs}")
    if link_counts and any(c != k_expected for c in link_counts):
        problems.append(f"plan links per agent {sorted(set(link_counts))}, expected {k_expected}")

    sim_s, wall_s = metrics.get("sim_time_s"), metrics.get("wall_time_s")
    cmed = [
        a["tick_cpu_ms"]["median"] for a in agents if (a.get("tick_cpu_ms") or {}).get("median") is not None
    ]
    cp99 = [a["tick_cpu_ms"]["p99"] for a in agents if (a.get("tick_cpu_ms") or {}).get("p99") is not None]
    smed_cpu = [
        a["step_cpu_ms"]["median"] for a in agents if (a.get("step_cpu_ms") or {}).get("median") is not None
    ]
    return {
        "uavs": uavs,
        "neighbours": k_expected,
        "agent_tick_ms": {
            "median": float(np.median(med)) if med else None,
            "p99": float(np.max(p99)) if p99 else None,
            "max": float(np.max(mx)) if mx else None,
        },
        "agent_solve_ms": {
            "median": float(np.median(smed)) if smed else None,
            "p99": float(np.max(sp99)) if sp99 else None,
        },
        "agent_tick_cpu_ms": {
            "median": float(np.median(cmed)) if cmed else None,
            "p99": float(np.max(cp99)) if cp99 else None,
        },
        "agent_step_cpu_ms": {"median": float(np.median(smed_cpu)) if smed_cpu else None},
        "sim_over_wall": sim_s / wall_s if sim_s and wall_s else None,
        "sim_time_s": sim_s,
        "wall_time_s": wall_s,
        "peak_rss_mb_per_agent": rss_mean,
        "peak_rss_mb_per_agent_max": rss_max,
        "processes": len(set(pids)),
        "processes_ok": not problems,
        "problems": problems,
        "ticks_per_agent": {"min": min(ticks), "max": max(ticks)} if ticks else None,
        "deadline_miss_rate": metrics.get("deadline_miss_rate"),
        "stale_neighbour_ticks": int(sum(a.get("stale_neighbour_ticks") or 0 for a in agents)),
        "solver_failures": int(sum(a.get("solver_failures") or 0 for a in agents)),
        "formation_rmse_m": metrics.get("formation_rmse_m"),
        "min_separation_m": metrics.get("min_separation_m"),
    }


def controller_baseline(cfg, skip_s: float = 1.0, cold_steps: int = 60) -> dict:
    """Bare ``NmpcController.step`` CPU [ms] (summarize) of an in-process run of ``cfg``, and the in-process tick
    CPU; then ``cold_steps`` ticks of the same run with a ``COLD_IDLE_S`` sleep before every agent's tick
    (``*_cold``): the same code woken cold, as the processes run it (0 skips them)."""
    from swarmrt.metrics import summarize
    from swarmrt.run.inprocess import run_inprocess

    skip = int(round(skip_s / cfg.nmpc.dt))
    out = {}
    for suffix, steps, idle in (("", None, 0.0), ("_cold", cold_steps, COLD_IDLE_S)):
        if steps == 0:
            continue
        rec = run_inprocess(cfg, steps=None if steps is None else skip + steps, idle_s=idle)
        out[f"controller_step_cpu_ms{suffix}"] = summarize(
            np.concatenate([a.step_cpu_ms[skip:] for a in rec.agents])
        )
        out[f"inprocess_tick_cpu_ms{suffix}"] = summarize(
            np.concatenate([a.tick_cpu_ms[skip:] for a in rec.agents])
        )
    return out


def failed_row(uavs: int, neighbours: int, error: str) -> dict:
    return {"uavs": uavs, "neighbours": min(neighbours, uavs - 1), "error": error, "processes_ok": False}


def _ratio(a: Any, b: Any) -> float | None:
    return b / a if a and b is not None else None


def compare(rows: list[dict], small: int = COMPARE[0], large: int = COMPARE[1]) -> dict | None:
    """Per-agent cost at M = ``large`` over M = ``small`` (pure); None unless both ran."""
    by = {r["uavs"]: r for r in rows if "error" not in r}
    if small not in by or large not in by:
        return None
    a, b = by[small], by[large]
    cpu_a, cpu_b = a.get("agent_tick_cpu_ms") or {}, b.get("agent_tick_cpu_ms") or {}
    return {
        "small": small,
        "large": large,
        "neighbours": [a["neighbours"], b["neighbours"]],
        "tick_median_ratio": _ratio(a["agent_tick_ms"]["median"], b["agent_tick_ms"]["median"]),
        "tick_p99_ratio": _ratio(a["agent_tick_ms"]["p99"], b["agent_tick_ms"]["p99"]),
        "solve_median_ratio": _ratio(a["agent_solve_ms"]["median"], b["agent_solve_ms"]["median"]),
        "tick_cpu_median_ratio": _ratio(cpu_a.get("median"), cpu_b.get("median")),
        "peak_rss_ratio": _ratio(a["peak_rss_mb_per_agent"], b["peak_rss_mb_per_agent"]),
    }


def compare_line(c: dict | None) -> str:
    if c is None:
        return f"(M={COMPARE[0]} vs M={COMPARE[1]}: not both measured)"

    def f(x):
        return "n/a" if x is None else f"{x:.2f}x"

    return (
        f"per-agent cost M={c['large']} / M={c['small']} (K = {c['neighbours'][1]} / {c['neighbours'][0]}): "
        f"tick median {f(c['tick_median_ratio'])}, tick p99 {f(c['tick_p99_ratio'])}, solve median "
        f"{f(c['solve_median_ratio'])}, tick CPU median {f(c['tick_cpu_median_ratio'])}, peak RSS "
        f"{f(c['peak_rss_ratio'])} (wall-clock figures include CPU contention: "
        f"{os.cpu_count()} cores here)"
    )


# ---------------------------------------------------------------------------------------------- running
def run_size(m: int, args: argparse.Namespace, out: Path) -> dict:
    import json

    from swarmrt.config import ConfigError, load_config
    from swarmrt.run.launch import Launcher, tail

    try:
        cfg = load_config(None, size_overrides(m, args))
    except ConfigError as exc:
        return failed_row(m, args.neighbours, f"config: {exc}")
    if cfg.n_uav != m:
        return failed_row(m, args.neighbours, f"scenario has {cfg.n_uav} UAVs, asked for {m}")
    launcher = Launcher(cfg, out, quiet=True)
    load0 = _loadavg()
    t0 = time.monotonic()
    try:
        launcher.start()
        rc = launcher.wait()
    finally:
        launcher.stop()
    total = time.monotonic() - t0
    load = {"loadavg_1min_before": load0, "loadavg_1min_after": _loadavg()}
    path = out / "metrics.json"
    if rc != 0 or not path.is_file():
        bad = [c for c in launcher.children if c.proc.returncode not in (0, None)]
        what = (
            f"{bad[0].name} exited {bad[0].proc.returncode}: {tail(bad[0].log, 5)}"
            if bad
            else "no metrics.json"
        )
        row = failed_row(m, args.neighbours, f"run failed (rc {rc}): {what}")
        row.update(run_dir=str(out), total_wall_s=total, **load)
        return row
    observed = {
        "pids": {
            r: [c.proc.pid for c in launcher.children if c.role == r] for r in ("agent", "sim", "supervisor")
        }
    }
    row = build_row(json.loads(path.read_text()), m, args.neighbours, observed)
    row.update(run_dir=str(out), total_wall_s=total, **load)
    row.update(controller_baseline(cfg))
    cpu, bare = row["agent_tick_cpu_ms"]["median"], row["controller_step_cpu_ms"]["median"]
    row["tick_over_controller"] = cpu / bare if cpu is not None and bare else None
    cold = (row.get("controller_step_cpu_ms_cold") or {}).get("median")
    row["tick_over_controller_cold"] = cpu / cold if cpu is not None and cold else None
    return row


def _loadavg() -> float | None:
    try:
        return os.getloadavg()[0]
    except OSError:
        return None


def _print(rows: list[dict], cmp: dict | None) -> None:
    hdr = (
        f"{'M':>4} {'K':>2} {'procs':>5} | {'tick med':>8} {'p99':>7} | {'solve med':>9} {'p99':>6} | "
        f"{'cpu med':>7} {'p99':>6} | {'ctrl':>5} {'x':>5} | {'sim/wall':>8} | {'RSS mean':>8} {'max':>6} MB | ok"
    )
    print(hdr)
    print("-" * len(hdr))

    def f(x, w, d=2):
        return f"{'-':>{w}}" if x is None else f"{x:{w}.{d}f}"

    for r in rows:
        if "error" in r:
            print(f"{r['uavs']:>4} {r['neighbours']:>2}  FAILED: {r['error']}")
            continue
        t, s, c = r["agent_tick_ms"], r["agent_solve_ms"], r.get("agent_tick_cpu_ms") or {}
        print(
            f"{r['uavs']:>4} {r['neighbours']:>2} {r['processes']:>5} | {f(t['median'], 8)} {f(t['p99'], 7)} | "
            f"{f(s['median'], 9)} {f(s['p99'], 6)} | {f(c.get('median'), 7)} {f(c.get('p99'), 6)} | "
            f"{f((r.get('controller_step_cpu_ms') or {}).get('median'), 5)} {f(r.get('tick_over_controller'), 5)} | "
            f"{f(r['sim_over_wall'], 8)} | {f(r['peak_rss_mb_per_agent'], 8, 1)} "
            f"{f(r['peak_rss_mb_per_agent_max'], 6, 1)}    | {'yes' if r['processes_ok'] else 'NO'}"
        )
        for p in r.get("problems", []):
            print(f"      problem: {p}")
    print(
        "(ms; median = median of per-agent medians, p99 = largest per-agent p99; tick and solve are wall "
        "clock and include CPU contention, cpu is the agent thread's CPU time per tick; ctrl = bare "
        "NmpcController.step CPU median in-process, x = cpu med / ctrl)"
    )
    print(compare_line(cmp))


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    root = args.out or Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-bench-swarm"
    rows = []
    bar = tqdm(args.sizes, desc="bench swarm", unit="run", file=sys.stderr, disable=None)
    for m in bar:
        bar.set_postfix_str(f"M={m}")
        rows.append(run_size(m, args, root / f"size-{m}"))
    bar.close()
    cmp = compare(rows)
    out = {
        "benchmark": "swarm",
        "scenario": SCENARIO,
        "duration_s": args.duration,
        "neighbours_requested": args.neighbours,
        "overrides": list(args.set),
        "sizes": rows,
        "compare": cmp,
        "compare_text": compare_line(cmp),
        "protocol": __doc__.strip(),
        "machine": machine_info("casadi solvers single-threaded; one process per agent"),
        "runs": str(root),
    }
    _print(rows, cmp)
    print(f"run folders in {root}/")
    if args.json:
        from swarmrt.fileio import atomic_write_json

        atomic_write_json(args.json, out)
        print(f"wrote {args.json}")
    return 0 if all("error" not in r and r["processes_ok"] for r in rows) else 1
