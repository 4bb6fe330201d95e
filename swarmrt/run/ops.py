"""The operator's console commands: ``swarmrt status``, ``swarmrt estop``, ``swarmrt mode``.

Each opens its own zenoh session (``--zenoh-config`` on a ground station or with the operator's certificate;
``--connect`` endpoints on one host) and closes it before it exits.

``status`` listens for ``--wait`` seconds (zenoh 1.10 clients can miss liveliness queried at once: wait
about a second) and prints who is alive (the liveliness tokens), each process's config fingerprint and
whether it is the supervisor's, each agent's mode, tick, tick time, vehicle and link quality from its
``AgentStatus`` heartbeats (plans received per second from all neighbours and the neighbour-ticks it flew on
a stale plan, both over the window), each agent's host-clock offset to the supervisor's (``clock ms``,
:mod:`swarmrt.timesync`; ``!`` above the threshold) and this host's own, and the supervisor's newest
formation metrics. ``--json`` prints the
same as JSON. Exit 0; 3 when a fingerprint differs from the supervisor's; 1 when nothing was heard.

``estop`` and ``mode`` put an :class:`~bus_schemas.EStop` / :class:`~bus_schemas.ModeRequest` five times
50 ms apart (the first put of a fresh session can be lost), after waiting up to 2 s for a subscriber;
exit 1 if nobody subscribes. An e-stop latches in every agent (an NMPC hover, not a motor cut).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from bus_schemas import AgentStatus, EStop, FormationMetrics, Header, ModeRequest, keys
from swarmrt.bus import Bus, BusConfig
from swarmrt.config import ConfigError, load_config
from swarmrt.configgate import REFERENCE, tokens_by_name
from swarmrt.timesync import WARN_MS, TimeProbe

REPEATS, REPEAT_S = 5, 0.05


def add_bus_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default=None, help="run config YAML (its swarm id and bus.zenoh_config)")
    p.add_argument("--swarm", default=None, help="swarm id (instead of --config)")
    p.add_argument("--zenoh-config", default=None, help="zenoh JSON5 file (ground station / operator cert)")
    p.add_argument("--connect", action="append", default=[], help="zenoh endpoint to connect to (repeatable)")
    p.add_argument("--mode", dest="zmode", choices=("peer", "client"), default="peer",
                   help="zenoh mode with --connect (client of a router, or a peer of the processes)")  # fmt: skip


def open_args(args: argparse.Namespace) -> tuple[str, BusConfig]:
    """``(swarm, bus config)`` from the command line; ConfigError naming what is missing."""
    zfile = args.zenoh_config
    swarm = args.swarm
    if args.config:
        cfg = load_config(args.config)
        swarm = swarm or cfg.swarm
        zfile = zfile or (None if args.connect else cfg.bus.zenoh_config)
    if swarm is None:
        raise ConfigError("give --config RUN.yaml or --swarm ID")
    keys.swarm_prefix(swarm)
    if zfile:
        return swarm, BusConfig(config_file=zfile)
    if not args.connect:
        raise ConfigError("give --zenoh-config FILE, --connect ENDPOINT or a --config with bus.zenoh_config")
    return swarm, BusConfig(mode=args.zmode, connect=list(args.connect), multicast_scouting=False)


def _agents(statuses: dict[int, list[tuple[float, AgentStatus]]]) -> dict[str, dict]:
    out = {}
    for uav, seen in sorted(statuses.items()):
        (w0, s0), (w1, s1) = seen[0], seen[-1]
        dt = w1 - w0
        out[f"uav{uav}"] = {
            "mode": s1.mode,
            "k": s1.k,
            "t": s1.t,
            "tick_ms": s1.tick_ms,
            "deadline_misses": s1.deadline_misses,
            "vehicle_lost": s1.vehicle_lost,
            "plans_per_s": (s1.plans_received - s0.plans_received) / dt if dt > 0 else None,
            "stale_neighbour_ticks": s1.neighbours_stale - s0.neighbours_stale if dt > 0 else None,
            "plans_dropped_injected": s1.plans_dropped_injected,
            "clock_offset_ms": s1.clock_offset_ms,
            "clock_rtt_ms": s1.clock_rtt_ms,
        }
    return out


def collect(bus: Bus, swarm: str, wait_s: float) -> dict:
    """What ``status`` reports (module docstring), heard over ``wait_s`` seconds."""
    live = bus.liveliness(keys.all_alive(swarm))
    st = bus.subscribe(keys.all_statuses(swarm), AgentStatus, capacity=256)
    fm = bus.subscribe(keys.metrics(swarm), FormationMetrics, capacity=4)
    probe = TimeProbe(bus, swarm, "operator", period_s=0.25)  # this host's clock against the supervisor's
    statuses: dict[int, list[tuple[float, AgentStatus]]] = {}
    metrics = None
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        for _, s, wall in st.drain():
            statuses.setdefault(s.uav, []).append((wall, s))
        for _, m, _ in fm.drain():
            metrics = m
        st.wait(min(0.05, max(end - time.monotonic(), 0.0)))
    alive = live.alive()
    own = probe.estimate()
    probe.close()
    roles: dict[str, set[str]] = {}
    for key in alive:
        try:
            role, ident = keys.parse_alive(key)
        except ValueError:
            continue
        if role != "config":
            roles.setdefault(ident, set()).add(role)
    configs = {n: sorted(f) for n, f in tokens_by_name(alive).items()}
    ref = configs.get(REFERENCE, [None])[0]
    differ = sorted(n for n, f in configs.items() if ref is not None and f != [ref])
    return {
        "swarm": swarm,
        "alive": {n: sorted(r) for n, r in sorted(roles.items())},
        "config": {"reference": ref, "fingerprints": configs, "differ": differ},
        "agents": _agents(statuses),
        "clock": {
            "warn_ms": WARN_MS,
            "here": None if own is None else {"offset_ms": own[0], "rtt_ms": own[1]},
        },
        "formation": None if metrics is None else {
            "t": metrics.t, "formation_err_m": metrics.formation_err_m,
            "min_separation_m": metrics.min_separation_m,
        },
    }  # fmt: skip


def _f(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def print_status(rep: dict) -> None:
    alive, conf = rep["alive"], rep["config"]
    ground = [f"{n} {'up' if n in alive else 'not seen'}" for n in ("router", "sim", "supervisor")]
    uavs = sorted({n for n in alive if n.startswith("uav")} | set(rep["agents"]), key=lambda n: int(n[3:]))
    n_up = sum("agent" in alive.get(n, []) for n in uavs)
    print(f"swarm {rep['swarm']}: {', '.join(ground)}; agents alive {n_up}; "
          f"config fingerprint {conf['reference'] or '- (no supervisor)'}")  # fmt: skip
    print(f"{'name':<11}{'tokens':<24}{'config':<26}{'mode':<7}{'k':>7}{'tick ms':>9}{'plans/s':>9}"
          f"{'stale':>7}{'clock ms':>10}  vehicle")  # fmt: skip
    for n in [*(x for x in ("sim", "supervisor") if x in alive or x in conf["fingerprints"]), *uavs]:
        a = rep["agents"].get(n, {})
        fps = conf["fingerprints"].get(n, [])
        cf = ",".join(fps) or "-"
        cf += " DIFFERS" if n in conf["differ"] else ""
        veh = "-" if not a else ("LOST" if a["vehicle_lost"] else "ok")
        off = a.get("clock_offset_ms")
        clk = _f(off, "+.2f") + ("!" if off is not None and abs(off) > rep["clock"]["warn_ms"] else "")
        print(f"{n:<11}{','.join(alive.get(n, [])) or '-':<24}{cf:<26}{a.get('mode', '-'):<7}"
              f"{_f(a.get('k'), 'd'):>7}{_f(a.get('tick_ms'), '.2f'):>9}{_f(a.get('plans_per_s'), '.1f'):>9}"
              f"{_f(a.get('stale_neighbour_ticks'), 'd'):>7}{clk:>10}  {veh}")  # fmt: skip
    here = rep["clock"]["here"]
    if here is not None:
        print(f"this host's clock: {here['offset_ms']:+.2f} ms off the supervisor's (round trip "
              f"{here['rtt_ms']:.2f} ms); clock ms = each agent's offset, ! above {rep['clock']['warn_ms']:g} ms")  # fmt: skip
    if rep["formation"]:
        f = rep["formation"]
        print(f"formation at t={f['t']:.2f} s: error {f['formation_err_m']:.3f} m, "
              f"min separation {f['min_separation_m']:.3f} m")  # fmt: skip
    if conf["differ"]:
        print(f"config differs from the supervisor's: {', '.join(conf['differ'])}", file=sys.stderr)


def cmd_status(args: argparse.Namespace) -> int:
    try:
        swarm, bcfg = open_args(args)
    except (ConfigError, ValueError) as exc:
        print(f"swarmrt status: {exc}", file=sys.stderr)
        return 2
    with Bus(bcfg) as bus:
        rep = collect(bus, swarm, args.wait)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print_status(rep)
    if not rep["alive"] and not rep["agents"]:
        print(f"swarmrt status: nothing of swarm {swarm!r} heard in {args.wait:g} s", file=sys.stderr)
        return 1
    return 3 if rep["config"]["differ"] else 0


def _send(args: argparse.Namespace, key_of, make) -> int:
    try:
        swarm, bcfg = open_args(args)
    except (ConfigError, ValueError) as exc:
        print(f"swarmrt {args.command}: {exc}", file=sys.stderr)
        return 2
    with Bus(bcfg) as bus:
        pub = bus.publisher(key_of(swarm), block=True, priority="real_time")
        if not pub.wait_matching(args.wait):
            print(f"swarmrt {args.command}: nobody subscribes to {key_of(swarm)} (is the swarm up?)",
                  file=sys.stderr)  # fmt: skip
            return 1
        for seq in range(REPEATS):
            pub.put(make(Header(src=args.src, seq=seq, stamp=time.time())))
            time.sleep(REPEAT_S)
    print(f"swarmrt {args.command}: sent to swarm {swarm}")
    return 0


def cmd_estop(args: argparse.Namespace) -> int:
    return _send(args, keys.estop, lambda h: EStop(header=h, reason=args.reason))


def cmd_mode(args: argparse.Namespace) -> int:
    return _send(args, keys.mode, lambda h: ModeRequest(header=h, target=args.uav, mode=args.mode_name))
