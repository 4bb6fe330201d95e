"""``swarmrt bench live``: what the live view (``swarmrt run --live``) costs the agents' control loop.

Protocol. ``--pairs`` pairs of realtime runs of the README's demo config (``swarmrt demo``: preset ``demo``,
3 UAVs, DM-NMPC, 10 % loss and 50 ms delay on the plan links) with ``clock=realtime`` and ``duration_s`` =
``--duration``, each as real processes (:class:`swarmrt.evaluation.faults.procs.LiveRun`: the Launcher, free
loopback ports, every child stopped at the end), one run after the other. In each pair one run is WITH the
live view (``supervisor.live_port`` = a free port, and a WebSocket client in this process that connects as
soon as the server is up, subscribes to every channel as it is advertised and reads every message for the
whole run, counting them: a server nobody watches does almost no work) and one WITHOUT (no live view, no
client; run.mcap is recorded in both, so the difference is the live view alone). The order alternates
with, without, without, with, ... (ABBA): a drift of the machine's load over the bench (other jobs, caches,
clocks) then hits both conditions alike instead of biasing whichever runs later.

Figures per condition, from each run's metrics.json: the deadline-miss rate = the agents' deadline misses /
their ticks (a tick misses when its wall time exceeds ``agent.deadline_ms``, default the 50 ms period),
pooled over the condition's runs, and the same per UAV; agent ``tick_ms``: the median of the per-agent
medians, the median and the max of the per-agent p99s (metrics.json holds per-agent percentiles only).
CPU: utime + stime of the supervisor, of the agents summed and of this process (the client, "cli") from
``/proc/PID/stat`` every 0.25 s; ``cpu_pct`` = CPU s / wall s from the run's first ``ticks.csv`` row to the
last sample with every agent alive (the run proper: start-up and the supervisor's plots left out). The
client's messages, bytes, messages/s (count over its first to last message). Result: ``miss_rate_diff`` =
pooled rate with - without (and per pair: their spread is the noise), against the target: with - without
< 0.5 percentage points (``met``).

Caveat: the client runs in this process on the same cores, as a viewer on the same laptop would; it counts
messages without decoding them (a real viewer does more, in its own process).
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.util
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarmrt.bench import machine_info

TARGET_DIFF = 0.005  # with - without, as a fraction of ticks
CONDITIONS = ("with_live", "without_live")
SAMPLE_S, CONNECT_TIMEOUT_S = 0.25, 120.0  # CPU sampling period; how long the client retries to connect [s]
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
_CLK = os.sysconf("SC_CLK_TCK")
WIDTHS = (4, 6, 5, 7, 17, 8, 7, 7, 8, 8, 8, 12)  # the table's columns after the first


class Client:
    """A Foxglove WebSocket client on its own thread: subscribes to every channel advertised, counts the
    MessageData frames until :meth:`close` or the server goes away."""

    def __init__(self, port: int) -> None:
        self.url, self.stop = f"ws://127.0.0.1:{port}", threading.Event()
        self.messages, self.bytes, self.channels, self.error = 0, 0, set[int](), None
        self.t_first, self.t_last = 0.0, 0.0  # monotonic times of the first and the last message
        self.thread = threading.Thread(target=self._main, name="bench-live-client", daemon=True)
        self.thread.start()

    def _main(self) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            asyncio.run(self._run())
        except ConnectionClosed:  # the run ended: the supervisor stopped its server (recv or send)
            pass
        except Exception as exc:  # noqa: BLE001 (reported in the JSON, the run goes on)
            self.error = repr(exc)

    async def _connect(self) -> Any:
        from websockets.asyncio.client import connect

        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while True:
            try:
                return await connect(self.url, subprotocols=SUBPROTOCOLS, open_timeout=5, max_size=None)
            except Exception:
                if self.stop.is_set() or time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.1)  # the supervisor has not started its server yet

    async def _run(self) -> None:
        async with await self._connect() as ws:
            sub = 0
            while not self.stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                if isinstance(frame, bytes):
                    if frame[:1] == b"\x01":  # MessageData
                        self.t_last = time.monotonic()
                        self.t_first = self.t_first or self.t_last
                        self.messages, self.bytes = self.messages + 1, self.bytes + len(frame)
                    continue
                msg = json.loads(frame)
                if msg.get("op") != "advertise":
                    continue
                new = [c["id"] for c in msg["channels"] if c["id"] not in self.channels]
                self.channels.update(new)
                subs = [{"id": sub + i, "channelId": c} for i, c in enumerate(new, 1)]
                sub += len(new)
                if subs:
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def close(self) -> dict[str, Any]:
        self.stop.set()
        self.thread.join(10)
        span = self.t_last - self.t_first
        return {"messages": self.messages, "bytes": self.bytes, "channels": len(self.channels),
                "msgs_per_s": self.messages / span if span > 0 else None, "error": self.error}  # fmt: skip


def _cpu_s(pids: list[int]) -> float | None:
    """utime + stime [s] summed over ``pids`` (None if one cannot be read)."""
    try:
        f = [Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[11:13] for pid in pids]
    except OSError:
        return None
    return sum(int(u) + int(k) for u, k in f) / _CLK


def run_one(live: bool, duration: float, out: Path, extra: list[str]) -> dict[str, Any]:
    """One realtime run of the demo config, with or without the live view (+ client); its JSON row."""
    from swarmrt.config import load_config
    from swarmrt.evaluation.faults.procs import LiveRun, ticks_rows
    from swarmrt.run.launch import free_ports

    port = free_ports(1)[0] if live else None
    sets = ["clock=realtime", f"duration_s={duration:g}", "sim.startup_timeout_s=120", *extra]
    cfg = load_config(None, [*sets, *([f"supervisor.live_port={port}"] if live else [])], preset="demo")
    row: dict[str, Any] = {"condition": CONDITIONS[0] if live else CONDITIONS[1], "run_dir": str(out),
                           "live_port": port, "loadavg_1min_before": os.getloadavg()[0]}  # fmt: skip
    first = last = rc = None
    with LiveRun(cfg, out, managed=True) as run:
        client = Client(port) if port is not None else None
        kids = run.launcher.children
        pids = {r: [c.proc.pid for c in kids if c.role == r] for r in ("supervisor", "agent")}
        deadline = time.monotonic() + 3 * duration + 180
        while (rc := run.join(SAMPLE_S)) is None and time.monotonic() < deadline:
            s = (time.monotonic(), _cpu_s(pids["supervisor"]), _cpu_s(pids["agent"]), _cpu_s([os.getpid()]))
            if None not in s:
                first = s if first is None and ticks_rows(out) > 0 else first
                last = s
        row["client"] = client.close() if client is not None else None
    row.update(rc=rc, loadavg_1min_after=os.getloadavg()[0])
    if first is not None and last is not None and last[0] > first[0]:
        for i, who in ((1, "supervisor"), (2, "agents"), (3, "bench_process")):
            row[f"{who}_cpu_pct"] = 100 * (last[i] - first[i]) / (last[0] - first[0])
    m = json.loads(path.read_text()) if (path := out / "metrics.json").is_file() else {}  # written atomically
    if rc != 0 or not m.get("per_uav"):
        row["error"] = f"run failed (rc {rc}); logs in {out}/logs"
        return row
    row.update({k: m.get(k) for k in ("verdict", "deadline_miss_rate", "wall_time_s", "sim_time_s")})
    row["per_uav"] = {
        u: {k: p[k] for k in ("ticks", "deadline_misses", "tick_ms")} for u, p in m["per_uav"].items()
    }
    return row


def _rate(misses: int, ticks: int) -> float | None:
    return misses / ticks if ticks else None


def _mean(key: str, src: list[dict[str, Any]]) -> float | None:
    v = [x[key] for x in src if x.get(key) is not None]
    return float(np.mean(v)) if v else None


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One condition's figures from its run rows (pure; failed runs are counted, not pooled)."""
    ok = [r for r in rows if "error" not in r]
    agents = [p for r in ok for p in r["per_uav"].values()]
    uavs = sorted({u for r in ok for u in r["per_uav"]}, key=int)
    per = {u: [r["per_uav"][u] for r in ok if u in r["per_uav"]] for u in uavs}
    med = [p["tick_ms"]["median"] for p in agents if p["tick_ms"]["median"] is not None]
    p99 = [p["tick_ms"]["p99"] for p in agents if p["tick_ms"]["p99"] is not None]
    clients = [r["client"] for r in ok if r.get("client")]
    misses, ticks = sum(p["deadline_misses"] for p in agents), sum(p["ticks"] for p in agents)
    return {
        "runs": len(rows), "failed_runs": len(rows) - len(ok), "ticks": ticks, "deadline_misses": misses,
        "deadline_miss_rate": _rate(misses, ticks),
        "per_uav_deadline_miss_rate": {
            u: _rate(sum(p["deadline_misses"] for p in ps), sum(p["ticks"] for p in ps))
            for u, ps in per.items()
        },
        "tick_ms": {"median": float(np.median(med)) if med else None,
                    "p99_median": float(np.median(p99)) if p99 else None,
                    "p99_max": float(np.max(p99)) if p99 else None},
        "supervisor_cpu_pct": _mean("supervisor_cpu_pct", ok), "agents_cpu_pct": _mean("agents_cpu_pct", ok),
        "bench_process_cpu_pct": _mean("bench_process_cpu_pct", ok),
        "client_messages": sum(c["messages"] for c in clients) if clients else None,
        "client_msgs_per_s": _mean("msgs_per_s", clients),
    }  # fmt: skip


def measure(pairs: int, duration: float, out: Path, extra: list[str]) -> dict[str, Any]:
    """Run the ABBA sequence (module docstring); returns the JSON-ready report."""
    from tqdm import tqdm

    order = [(i, live) for i in range(pairs) for live in ((True, False) if i % 2 == 0 else (False, True))]
    rows: list[dict[str, Any]] = []
    for i, live in tqdm(order, desc="bench live", unit="run", file=sys.stderr, disable=None):
        rows.append(
            {"pair": i, **run_one(live, duration, out / f"pair{i}-{'with' if live else 'without'}", extra)}
        )
    conds = {c: summarize([r for r in rows if r["condition"] == c]) for c in CONDITIONS}
    a, b = (conds[c]["deadline_miss_rate"] for c in CONDITIONS)
    diff = a - b if a is not None and b is not None else None
    per_pair = []
    for i in range(pairs):
        r = {x["condition"]: x.get("deadline_miss_rate") for x in rows if x["pair"] == i and "error" not in x}
        w, wo = r.get(CONDITIONS[0]), r.get(CONDITIONS[1])
        per_pair.append(w - wo if w is not None and wo is not None else None)
    live = [r for r in rows if r["condition"] == CONDITIONS[0]]
    live_ok = all((r.get("client") or {}).get("messages", 0) > 0 for r in live)
    return {
        "pairs": pairs, "duration_s": duration, "config": "preset demo + clock=realtime", "overrides": extra,
        "order": [CONDITIONS[0] if x else CONDITIONS[1] for _, x in order],
        "conditions": conds, "miss_rate_diff": diff, "miss_rate_diff_per_pair": per_pair,
        "client_received_in_every_live_run": live_ok,
        "target": {"max_diff": TARGET_DIFF,
                   "met": None if diff is None or not live_ok else diff < TARGET_DIFF},
        "runs": rows,
        "machine": machine_info("default (each process its own; the agents' torch as the demo sets it)"),
        "protocol": (__doc__ or "").strip(),
    }  # fmt: skip


def _f(x: float | None, fmt: str, scale: float = 1.0) -> str:
    return "n/a" if x is None else f"{scale * x:{fmt}}"


def print_table(rep: dict[str, Any]) -> None:
    print(f"realtime 3-UAV demo runs, {rep['duration_s']:g} s each, order {', '.join(rep['order'])}")
    head = ("condition", "runs", "ticks", "miss", "rate %", "per UAV %", "tick med", "p99 med", "p99 max",
            "sup CPU%", "agt CPU%", "cli CPU%", "client msg/s")  # fmt: skip
    print(f"{head[0]:<13} " + " ".join(f"{h:>{w}}" for h, w in zip(head[1:], WIDTHS, strict=True)))
    for name, c in rep["conditions"].items():
        per = "/".join(_f(v, ".2f", 100) for v in c["per_uav_deadline_miss_rate"].values()) or "n/a"
        t = [_f(t, ".2f") for t in c["tick_ms"].values()]
        print(f"{name:<13} {c['runs']:>4} {c['ticks']:>6} {c['deadline_misses']:>5} "
              f"{_f(c['deadline_miss_rate'], '.2f', 100):>7} {per:>17} {t[0]:>8} {t[1]:>7} {t[2]:>7} "
              f"{_f(c['supervisor_cpu_pct'], '.1f'):>8} {_f(c['agents_cpu_pct'], '.1f'):>8} "
              f"{_f(c['bench_process_cpu_pct'], '.1f'):>8} "
              f"{_f(c['client_msgs_per_s'], '.0f'):>12}")  # fmt: skip
    for r in (r for r in rep["runs"] if "error" in r):
        print(f"  FAILED pair {r['pair']} {r['condition']}: {r['error']}")
    pp, diff = ", ".join(_f(d, "+.2f", 100) for d in rep["miss_rate_diff_per_pair"]), rep["miss_rate_diff"]
    verdict = {None: "n/a", True: "met", False: "MISSED"}[met := rep["target"]["met"]]
    print("(tick ms: median of per-agent medians, median/max of per-agent p99s; CPU: % of one core)")
    print(f"live view cost: {_f(diff, '+.2f', 100)} pp deadline misses (with - without, pooled over "
          f"{rep['pairs']} pairs; per pair {pp}); target < {100 * TARGET_DIFF:g} pp: {verdict}")  # fmt: skip
    if met is False and diff is not None:
        print(f"  off by {_f(diff - TARGET_DIFF, '.2f', 100)} pp")
    if not rep["client_received_in_every_live_run"]:
        print("  the client received nothing in a live run: the live view was not exercised")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``swarmrt bench live``."""
    p.epilog = (
        "Duration: about 2 min on the 2-core machine with the defaults (2 pairs = 4 realtime runs of 20 s "
        "plus ~8 s start-up and shutdown each: 1 min 51 s for docs/bench/live.json). Progress bar per run "
        "on stderr when it is a terminal."
    )
    p.add_argument("--json", type=Path, default=None, help="write the report as JSON (atomically)")
    p.add_argument("--pairs", type=int, default=2, help="pairs of runs, with and without (default 2)")
    p.add_argument("--duration", type=float, default=20.0, help="seconds per run (realtime; default 20)")
    p.add_argument("--out", type=Path, default=None, help="run folders (default runs/<time>-bench-live)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="extra config override for every run (repeatable)")  # fmt: skip
    p.add_argument("--check", action="store_true", help="exit 1 if the target is missed")


def run(args: argparse.Namespace) -> int:
    """Run the benchmark, print the table, optionally write JSON; returns the exit code."""
    from swarmrt.fileio import atomic_write_json

    if args.pairs < 1 or args.duration <= 0:
        print("bench live: --pairs must be >= 1 and --duration > 0", file=sys.stderr)
        return 2
    if importlib.util.find_spec("websockets") is None:
        print("bench live: needs the websockets package (pip install -e '.[dev]')", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-bench-live"
    rep = measure(args.pairs, args.duration, out, args.set)
    print_table(rep)
    print(f"run folders in {out}/")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(args.json, rep)
        print(f"wrote {args.json}")
    return 1 if args.check and rep["target"]["met"] is not True else 0
