"""``swarmrt bench mavlink``: setpoint and telemetry latency over MAVLink, and the agent's CPU per tick.

Set-up. The simulated autopilot is its own process, as in production (``python -m swarmrt.bench.mavlink_peer
autopilot``: :class:`sim.mavlink.fleet.Fleet`, one UAV, PX4 flavour by default, its 100 Hz loop, on the
ground, disarmed, no disturbances), on loopback UDP. The agent's side is the product's backend as a run builds
it (``agents/mavlink_run.py``): :class:`agents.mavlink_vehicle.MavlinkVehicle` (``udpin:127.0.0.1:P``,
LOCAL_POSITION_NED asked at the phase's rate; its receiver and service threads), subclassed here only to
stamp, inside :class:`agents.mavlink_run.TickedVehicle`, which takes each tick from the swarm clock on the bus
(one ``SimClock`` per tick from a third process, ``mavlink_peer bus --clock``, as the sim publishes it in a
MAVLink run) and pairs it with the newest MAVLink state. Before measuring, the vehicle's start-up is over
(streams ACKed, AUTOPILOT_VERSION, PX4 parameters read; ArduPilot: GUIDED, where it takes setpoints); then
``WARMUP_S`` of ticks are discarded. Per rate R (default 20 and 50 Hz), the bench's tick loop runs at R Hz for
``--duration`` s: ``state()``, ``link_up()``, one :class:`~agents.vehicle.Setpoint`, ``send()``: the vehicle
calls of the agent's loop (``agents/process.py``), without the NMPC (its cost is the same on either backend:
``swarmrt bench nmpc``). Each tick's start is delayed by a random 0-10 ms (uniform, one autopilot period): the
agent's and the autopilot's loops both run on the monotonic clock, and without it the phase between them,
fixed for a whole run and set by chance at start, would decide the setpoint latency.

Clock: every stamp is ``time.monotonic_ns()`` (CLOCK_MONOTONIC, one clock for all processes of the host).

* Setpoint -> vehicle (``setpoint_ms``): from just before ``MavlinkVehicle.send()`` (ENU -> NED, message
  build, MAVLink 2 pack, ``sendto``) to the autopilot's handler having stored it (pymavlink ``parse_buffer``,
  the endpoint's checks, ``SimAutopilot.setpoint``). Matched by number: setpoint i carries east position
  i * 1 mm. Split at the ``recvfrom`` that read the datagram: ``setpoint_read_ms`` = UDP + the wait in the socket
  until the autopilot's next 100 Hz tick drains it (the endpoint never blocks: 0-10 ms, ~5 ms on average, most
  of the total) and ``setpoint_decode_apply_ms`` = decode + apply.
* Telemetry -> agent (``telemetry_ms``): from just before the autopilot packs and sends LOCAL_POSITION_NED
  (MAVLink 2 pack, ``sendto``) to the agent's receiver thread having stored it as the newest (select wake-up,
  pymavlink ``recv_match`` decode, the source check, the store under the vehicle's lock: ``state()`` hands it
  out from then on). Matched by ``time_boot_ms`` (one per message at <= 100 Hz). The time until the agent's
  next tick reads it is sampling, not latency, and not included.
* CPU per tick: ``tick_thread_cpu_us`` = ``time.thread_time_ns`` of the tick loop's thread over the tick's
  vehicle calls (split into ``state()``, ``link_up()``, setpoint + ``send()``); ``process_cpu_per_tick_us`` =
  ``time.process_time_ns`` (every thread of the agent's process: MAVLink receiver and service threads, zenoh's
  runtime) from one tick's start to the next. The second is the fair comparison: MAVLink decodes in its
  receiver thread, the bus backend decodes (pydantic validation) in ``state()`` on the tick thread.

Baseline in the same run: the bus (sim) backend, :class:`agents.sim_vehicle.SimBusVehicle` over zenoh on
``tcp/127.0.0.1`` against ``python -m swarmrt.bench.mavlink_peer bus`` (the bus sim's side of UAV 0:
liveliness token, DroneState at R Hz, Command drained), the same tick loop, after each MAVLink phase at the
same rate. Both phases thus have one zenoh session and one bus peer sending one message per tick (SimClock /
DroneState); MAVLink adds the autopilot's process and its UDP link, which also streams what the product asks
for besides LOCAL_POSITION_NED (ATTITUDE 20 Hz, SYS_STATUS, EXTENDED_SYS_STATE 2 Hz, the endpoint's
GLOBAL_POSITION_INT, HOME_POSITION, 1 Hz heartbeats). The 1-min load average is recorded around each phase (2
shared cores: other work shows in the tails).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import select
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.vehicle import Setpoint
from swarmrt.bench import machine_info
from swarmrt.metrics import summarize

RATES = (20.0, 50.0)
WARMUP_S = 1.0
JITTER_S = 0.01  # one period of the simulated autopilot's loop
START_TIMEOUT_S = 20.0
PLAN = np.full((17, 6), np.nan)  # an N = 16 plan, as the agent sends (neither backend reads it)


def _setpoint(i: int, seq_scale: float) -> Setpoint:
    z = np.zeros(3)
    pos = np.array([i * seq_scale, 0.0, 0.0])
    return Setpoint(i, i * 0.02, np.array([0.0, 0.0, 9.81]), z, pos, z, PLAN, "ok", 0.5)


def _free_port(udp: bool) -> int:
    from swarmrt.run.launch import free_ports  # lazy, as every heavy import here: the CLI imports this module

    return free_ports(1, udp=udp)[0]


class _Child:
    """A peer process; waits for its READY, and always ends it (SIGTERM, then kill) and reads its JSON line."""

    def __init__(self, *args: str) -> None:
        cmd = [sys.executable, "-m", "swarmrt.bench.mavlink_peer", *args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        self.report: dict = {}

    def __enter__(self) -> _Child:
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], START_TIMEOUT_S)
        if not ready or self.proc.stdout.readline().strip() != "READY":
            self.__exit__()
            raise RuntimeError(f"bench peer {self.proc.args[3]} did not start")
        return self

    def __exit__(self, *exc: object) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            out, _ = self.proc.communicate(timeout=10.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        lines = [ln for ln in (out or "").splitlines() if ln.startswith("{")]
        with contextlib.suppress(json.JSONDecodeError, IndexError):
            self.report = json.loads(lines[-1])


def _wait_ready(v: Any, backend: str, flavour: str) -> None:
    """Until the vehicle's start-up is over (see the module docstring); RuntimeError after START_TIMEOUT_S."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if backend == "bus":
            ok = v.state(timeout_s=0.1) is not None
        elif flavour == "px4":
            ok = v.has_position and {"COM_OF_LOSS_T", "COM_OBL_RC_ACT"} <= v.params.keys()
        else:  # ArduPilot takes setpoints in GUIDED only
            ok = v.has_position and v.capabilities is not None and v.request_mode("offboard")
        if ok:
            return
        time.sleep(0.05)
    raise RuntimeError(f"{backend} vehicle not ready after {START_TIMEOUT_S:g} s")


def _threads_cpu_s() -> dict[str, float]:
    """CPU time [s] (user + system, clock-tick resolution) of every thread of this process, by Python thread
    name (``mav1-rx`` / ``mav1-svc``: the vehicle's receiver / service thread); threads Python did not start
    (zenoh's runtime) summed as ``native``. Linux ``/proc`` only."""
    names = {t.native_id: t.name for t in threading.enumerate()}
    out: dict[str, float] = {}
    hz = os.sysconf("SC_CLK_TCK")
    for stat in Path("/proc/self/task").glob("*/stat"):
        try:
            f = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended
            continue
        name = names.get(int(stat.parent.name), "native")
        name = "zenoh-callback" if "pyo3" in name else name  # zenoh's callback thread, seen by Python
        out[name] = out.get(name, 0.0) + (int(f[11]) + int(f[12])) / hz
    return out


def tick_loop(v: Any, rate_hz: float, duration_s: float, seed: int) -> dict[str, Any]:
    """The bench's agent loop on vehicle ``v`` (module docstring): warm-up, then ``duration_s`` at ``rate_hz``.

    Returns the measured ticks' ``send_ns`` {setpoint number: ns}, ``thread_cpu_ns``
    (n, 3) (state(), link_up(), setpoint + send()), ``proc_cpu_ns`` (n,) (process CPU from each tick's start to
    the next), the window ``t0_ns``, ``t1_ns``, ``wall_s`` and each thread's CPU in it [% of one core]."""
    from swarmrt.bench.mavlink_peer import SEQ_SCALE

    rng = np.random.default_rng(seed)
    period, warm = 1.0 / rate_hz, int(round(WARMUP_S * rate_hz))
    n = warm + max(1, int(round(duration_s * rate_hz)))
    send_ns, proc = {}, np.zeros(n + 1, np.int64)
    parts = np.zeros((n, 3), np.int64)  # thread CPU [ns] of state(), link_up(), setpoint + send()
    t_next, t0_ns = time.monotonic(), 0
    for i in range(n):
        t_next += period
        time.sleep(
            max(0.0, t_next + rng.uniform(0.0, JITTER_S) - time.monotonic())
        )  # no spinning: CPU counts
        if i == warm:  # the window starts; the /proc read lands in the last warm-up tick
            threads0, t0_ns = _threads_cpu_s(), time.monotonic_ns()
        proc[i] = time.process_time_ns()
        c0 = time.thread_time_ns()
        v.state()
        c1 = time.thread_time_ns()
        v.link_up()
        c2 = time.thread_time_ns()
        sp = _setpoint(i, SEQ_SCALE)
        t_send = time.monotonic_ns()
        v.send(sp)
        parts[i] = (c1 - c0, c2 - c1, time.thread_time_ns() - c2)
        if i >= warm:
            send_ns[i] = t_send
    t_next += period
    time.sleep(max(0.0, t_next - time.monotonic()))
    proc[n] = time.process_time_ns()
    t1_ns, threads1 = time.monotonic_ns(), _threads_cpu_s()
    wall = (t1_ns - t0_ns) * 1e-9
    return {
        "threads_cpu_percent": {k: (c - threads0.get(k, 0.0)) / wall * 100.0 for k, c in threads1.items()},
        "send_ns": send_ns,
        "thread_cpu_ns": parts[warm:],
        "proc_cpu_ns": np.diff(proc)[warm:],
        "t0_ns": t0_ns,
        "t1_ns": t1_ns,
        "wall_s": wall,
    }


def _cpu_fields(loop: dict[str, Any]) -> dict[str, Any]:
    proc, parts = loop["proc_cpu_ns"], loop["thread_cpu_ns"] * 1e-3
    return {
        "ticks": int(proc.size),
        "tick_thread_cpu_us": summarize(parts.sum(axis=1)),
        "tick_thread_cpu_parts_median_us": dict(
            zip(("state", "link_up", "send"), map(float, np.median(parts, axis=0)), strict=True)
        ),
        "process_cpu_per_tick_us": summarize(proc * 1e-3),
        "process_cpu_percent": float(proc.sum() * 1e-9 / loop["wall_s"] * 100.0),
        "threads_cpu_percent": loop["threads_cpu_percent"],
    }


def _bus_peer(mine: int, rate_hz: float, clock: bool) -> _Child:
    args = ["bus", "--port", str(_free_port(udp=False)), "--connect", str(mine), "--rate", f"{rate_hz:g}"]
    return _Child(*args, *(["--clock"] if clock else []))


def mavlink_phase(rate_hz: float, duration_s: float, flavour: str, seed: int) -> dict[str, Any]:
    """One MAVLink phase at ``rate_hz``: latencies [ms] and CPU per tick [us] (module docstring)."""
    from agents.mavlink_run import TickedVehicle
    from swarmrt.bench.mavlink_peer import SWARM, StampedVehicle
    from swarmrt.bus import Bus, loopback_config

    port, mine = _free_port(udp=True), _free_port(udp=False)
    load0 = os.getloadavg()[0]
    with (
        Bus(loopback_config(mine)) as bus,
        _Child("autopilot", "--remote", str(port), "--flavour", flavour) as ap,
    ):
        mv = StampedVehicle(f"udpin:127.0.0.1:{port}", 1, rate_hz=rate_hz)
        tv = TickedVehicle(mv, bus, SWARM)
        try:
            with _bus_peer(mine, rate_hz, clock=True):
                _wait_ready(mv, "mavlink", flavour)
                loop = tick_loop(tv, rate_hz, duration_s, seed)
        finally:
            tv.close()
    rep = ap.report
    if "setpoints" not in rep:
        raise RuntimeError("the autopilot process sent no report")
    got = {i: (r, a) for i, r, a in rep["setpoints"]}
    sent = loop["send_ns"]
    sp = [(got[i][1] - t, got[i][0] - t, got[i][1] - got[i][0]) for i, t in sent.items() if i in got]
    sp_ms = np.array(sp, dtype=float).reshape(-1, 3) * 1e-6
    tx = dict(rep["telemetry"])
    t0, t1 = loop["t0_ns"], loop["t1_ns"]
    mine_tm = [(ms, t) for ms, t in mv.exposed if t0 <= t <= t1]
    tm_ms = np.array([t - tx[ms] for ms, t in mine_tm if ms in tx], dtype=float) * 1e-6
    return {
        "backend": "mavlink",
        "flavour": flavour,
        "rate_hz": rate_hz,
        "setpoint_ms": summarize(sp_ms[:, 0]),
        "setpoint_read_ms": summarize(sp_ms[:, 1]),
        "setpoint_decode_apply_ms": summarize(sp_ms[:, 2]),
        "setpoints_lost": len(sent) - len(sp),
        "telemetry_ms": summarize(tm_ms),
        "telemetry_hz": len(mine_tm) / loop["wall_s"],
        "telemetry_unmatched": len(mine_tm) - int(tm_ms.size),
        **_cpu_fields(loop),
        "vehicle": tv.report(),
        "autopilot_overruns": rep.get("overruns"),
        "autopilot_setpoints": rep.get("autopilot", {}).get("setpoints"),
        "loadavg_1min_before": load0,
        "loadavg_1min_after": os.getloadavg()[0],
    }


def bus_phase(rate_hz: float, duration_s: float, seed: int) -> dict[str, Any]:
    """The baseline at ``rate_hz``: the bus (sim) backend, the same tick loop (module docstring)."""
    from agents.sim_vehicle import SimBusVehicle
    from swarmrt.bench.mavlink_peer import SWARM
    from swarmrt.bus import Bus, loopback_config

    mine = _free_port(udp=False)
    load0 = os.getloadavg()[0]
    with Bus(loopback_config(mine)) as bus:
        v = SimBusVehicle(bus, SWARM, 0)
        try:
            with _bus_peer(mine, rate_hz, clock=False) as peer:
                _wait_ready(v, "bus", "")
                loop = tick_loop(v, rate_hz, duration_s, seed)
        finally:
            v.close()
    return {
        "backend": "bus",
        "rate_hz": rate_hz,
        **_cpu_fields(loop),
        "vehicle": {"states": v.stats.states, "skipped": v.stats.skipped, **v.stats.extra},
        "sim_commands": peer.report.get("commands"),
        "loadavg_1min_before": load0,
        "loadavg_1min_after": os.getloadavg()[0],
    }


def measure(rates: list[float], duration_s: float, flavour: str, seed: int = 0) -> dict[str, Any]:
    """Every phase (MAVLink, then the bus baseline, per rate); the JSON-ready report."""
    from tqdm import tqdm

    jobs = [(r, b) for r in rates for b in ("mavlink", "bus")]
    rows = []
    for i, (r, b) in enumerate(tqdm(jobs, desc="bench mavlink", unit="phase", file=sys.stderr, disable=None)):
        rows.append(
            mavlink_phase(r, duration_s, flavour, seed + i)
            if b == "mavlink"
            else bus_phase(r, duration_s, seed + i)
        )
    ratios = {}
    for r in rates:
        m, b = (next(x for x in rows if x["rate_hz"] == r and x["backend"] == k) for k in ("mavlink", "bus"))
        ratios[f"{r:g}"] = {
            f"{f}_median": m[f]["median"] / b[f]["median"] if b[f]["median"] else None
            for f in ("process_cpu_per_tick_us", "tick_thread_cpu_us")
        }
    return {
        "benchmark": "mavlink",
        "protocol": __doc__.strip(),
        "machine": machine_info("agent: one tick thread + the vehicle's own threads; peers in own processes"),
        "flavour": flavour,
        "rates_hz": list(rates),
        "duration_s": duration_s,
        "rows": rows,
        "cpu_ratio_mavlink_over_bus": ratios,
    }


def _print_table(rep: dict[str, Any]) -> None:
    print(f"MAVLink ({rep['flavour']}) vs bus, loopback; latency [ms] median / p90 / p99, CPU per tick [us]")
    hdr = (f"{'backend':<8} {'Hz':>3} {'ticks':>5} | {'setpoint -> autopilot':>22} {'decode':>6} {'lost':>4} | "
           f"{'telemetry -> agent':>20} {'Hz':>5} | {'tick thread CPU':>17} | {'process CPU/tick':>17} {'%':>5}")  # fmt: skip
    print(hdr)
    print("-" * len(hdr))

    def q(s: dict, w: int, f: str = ".2f") -> str:
        return f"{s['median']:{f}} {s['p90']:{f}} {s['p99']:{f}}".rjust(w)

    for r in rep["rows"]:
        if r["backend"] == "mavlink":
            lat = (f"{q(r['setpoint_ms'], 22)} {r['setpoint_decode_apply_ms']['median']:6.2f} "
                   f"{r['setpoints_lost']:>4} | {q(r['telemetry_ms'], 20)} {r['telemetry_hz']:5.1f}")  # fmt: skip
        else:
            lat = f"{'-':>22} {'-':>6} {'-':>4} | {'-':>20} {'-':>5}"
        print(f"{r['backend']:<8} {r['rate_hz']:>3g} {r['ticks']:>5} | {lat} | "
              f"{q(r['tick_thread_cpu_us'], 17, '.0f')} | {q(r['process_cpu_per_tick_us'], 17, '.0f')} "
              f"{r['process_cpu_percent']:5.2f}")  # fmt: skip
    for r in rep["rows"]:
        p = r["tick_thread_cpu_parts_median_us"]
        th = ", ".join(f"{k} {v:.2f}" for k, v in sorted(r["threads_cpu_percent"].items()) if v > 0)
        print(f"{r['backend']:<8} {r['rate_hz']:>3g} Hz tick thread, medians [us]: state() {p['state']:.0f}, "
              f"link_up() {p['link_up']:.0f}, setpoint + send() {p['send']:.0f}; threads [% CPU]: {th}")  # fmt: skip
    for r, x in rep["cpu_ratio_mavlink_over_bus"].items():
        a, b = x["process_cpu_per_tick_us_median"], x["tick_thread_cpu_us_median"]
        print(f"{r} Hz: MAVLink / bus CPU per tick, medians: process {a:.2f}x, tick thread {b:.2f}x")
    print("(decode = setpoint decode + apply in the autopilot, median; the rest of setpoint -> autopilot is UDP "
          "and the wait for the autopilot's next 100 Hz tick)")  # fmt: skip


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``swarmrt bench mavlink``."""
    p.epilog = (
        "Duration: about 1 min on the 2-core machine with the defaults (53 s for docs/bench/mavlink.json: 2 "
        "rates x 2 backends x (1 s warm-up + 10 s measured + ~2 s start-up)); --duration 1 about 17 s. "
        "Progress bar per phase on stderr when it is a terminal."
    )
    p.add_argument("--json", type=Path, default=None, help="write the report as JSON (atomically)")
    p.add_argument("--duration", type=float, default=10.0, help="measured seconds per phase (default 10)")
    p.add_argument(
        "--rates",
        default=",".join(f"{r:g}" for r in RATES),
        help="comma list of tick / telemetry rates [Hz], each >= 20",
    )
    p.add_argument("--flavour", choices=("px4", "ardupilot"), default="px4", help="simulated autopilot")
    p.add_argument("--seed", type=int, default=0, help="seed of the tick phase jitter")


def run(args: argparse.Namespace) -> int:
    """Run the benchmark, print the table, optionally write JSON; returns the exit code."""
    try:
        rates = [float(r) for r in args.rates.split(",") if r.strip()]
    except ValueError:
        rates = []
    if not rates or min(rates) < 20 or args.duration <= 0:
        print(
            "bench mavlink: --rates must be a comma list of rates >= 20 Hz, --duration > 0", file=sys.stderr
        )
        return 2
    rep = measure(rates, args.duration, args.flavour, args.seed)
    _print_table(rep)
    if args.json:
        from swarmrt.fileio import atomic_write_json

        atomic_write_json(args.json, rep)
        print(f"wrote {args.json}")
    return 0
