"""MAVLink rows of ``swarmrt eval faults`` for the processes and the network around the agents (group
``mavlink-net``, simulated PX4 autopilots, realtime; the bus twins are in :mod:`.kills`, :mod:`.outage` and
:mod:`.netdrop`).

* launcher killed mid-run (PX4): ``swarmrt run deploy/configs/mavlink-px4.yaml`` as a process, SIGKILLed at
  sim time ~4 s (a bus tap). Every child gets its parent-death SIGTERM at once; the sim process, which here
  *is* the autopilots, stops with the agents. Criterion: no process of the run left 10 s after the kill and
  every autopilot UDP port free again (no endpoint left flying in the background); ticks.csv readable up to
  <= 2 s of sim time before the kill, metrics.json readable (the bus row's); and what the dying agents sent
  their autopilots: no mode change after start-up, no disarm, no failsafe, no refused setpoint or mode request
  (the autopilots' own counters after the fleet stopped, the sim's ``autopilots closed`` log line), min
  separation >= d_min up to the kill. A hold *after* the launcher's death cannot be seen in this topology (the
  autopilots die with it); the hold after a companion's death is the ``mavlink`` group's agent-killed row.
* router outage of 3 s (PX4): :mod:`.outage`'s lab topology (a zenoh router; the sim and the supervisor its
  clients with the ground config, the agents with the drone config; ``deploy/configs/lab_wifi.yaml``) with
  ``vehicle.backend: mavlink``; the router SIGKILLed at ~4 s of ticks and restarted 3 s later. The agents lose
  the swarm clock, so they stop commanding; every UAV must be held within 0.5 m, by its agent's stall hold
  (:mod:`agents.mavlink_run`: the agent alive, its autopilot talking; ``stall_hold_worst_m``, from its braking
  path and hold point, in its report, with ``stall_hold_travel_m``) or
  by its autopilot's offboard-loss failsafe (the autopilot's own truth in the sim's report); ticks recorded
  after the outage, the gap marked (the bus row's criterion, where the sim's failsafe holds); and no refused
  setpoint or mode request (agents' and autopilots' counters, ``vehicle.per_uav``).
* one drone's plan link at 40 % real drop (PX4): :mod:`.netdrop`'s lab (two network namespaces the row
  creates, UAV 2's agent alone in namespace b), but the nftables rule on b's veth drops 40 % of the *TCP*
  packets each way (``meta l4proto tcp numgen random mod 100 < 40 counter drop``): every zenoh packet of
  the lossy agent (plans, the swarm clock, statuses), while its MAVLink link to its autopilot (UDP, across the
  same veth: ``vehicle.companion_hosts``) stays clean, as a companion's wire to its flight controller would.
  The bus row's criterion over the other UAVs (:func:`.netdrop.passes`: deadline misses < 1 %, formation
  RMSE of their pairs <= 0.05 m, their min separation >= d_min), the whole swarm's min separation >= d_min
  (the lossy UAV flies blind of its neighbours: it once passed one 0.29 m apart at 9 m/s before
  :func:`agents.mavlink_run.limit_setpoint`), and over MAVLink: the others' autopilots
  never fail safe, the lossy UAV is held within 0.5 m whenever it is (its agent's stall holds, from its final
  report where that arrived; its autopilot's failsafe, its own truth), no autopilot refuses a setpoint or mode request, and
  the rule dropped packets (its nft counter). Skipped without root and nftables.
"""

from __future__ import annotations

import json
import re
import socket
import subprocess
from pathlib import Path

from swarmrt.config import load_config
from swarmrt.evaluation.faults.mavlink import PX4, free_udp_base, mavlink_config, mavlink_sets
from swarmrt.evaluation.faults.mavlink_bus import vehicle_counters
from swarmrt.evaluation.faults.mavlink_links import autopilot_counts
from swarmrt.evaluation.faults.netdrop import (
    DROP_PERCENT,
    DURATION_S,
    FORMATION_RMSE_MAX,
    MISS_RATE_MAX,
    QUICK_DURATION_S,
    WARMUP_S,
    apart,
    launch,
    measure,
    passes,
)
from swarmrt.evaluation.faults.outage import held_through, outage_run
from swarmrt.evaluation.faults.outside import metrics
from swarmrt.evaluation.faults.procs import (
    ROOT,
    Tap,
    kill_all,
    kill_and_look,
    listen_ports,
    readable,
    swarmrt_run,
    ticks_rows,
    wait_for,
)
from swarmrt.evaluation.faults.rows import FaultRow, redo_command, skipped_row
from swarmrt.metrics import min_separation
from swarmrt.run.netns import NFT_TABLE, netns_lab, netns_unavailable, nft_ruleset
from swarmrt.run.runlog import read_ticks_csv

KILL_AT_S, LAG_S, HOLD_M = 4.0, 2.0, 0.5
GROUP = "mavlink-net"
PLAN_TABLE = "swrt_plandrop"


def _udp_bound(ports: list[int]) -> int:
    """How many of ``ports`` are still bound on 127.0.0.1 (UDP)."""
    bound = 0
    for p in ports:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", p))
            except OSError:
                bound += 1
    return bound


def launcher_killed_row(quick: bool, work: Path) -> FaultRow:
    """``swarmrt run`` of the PX4 deploy config SIGKILLed at sim time ~4 s (module docstring)."""
    sets = mavlink_sets("duration_s=60")
    cfg = load_config(ROOT / PX4, sets)
    out = work / "mavlink-launcher-killed"
    proc = swarmrt_run(out, PX4, *sets)
    try:
        wait_for(lambda: ticks_rows(out) >= 20, 120, "the first second of ticks.csv")  # the ports are up then
        tap = Tap(listen_ports(str(out)), cfg)
        try:
            tap.wait_sim_time(KILL_AT_S, 60)
            t_kill = tap.poll()
        finally:
            tap.close()
        left = kill_and_look(proc, out)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        kill_all(str(out))
    v, n = cfg.vehicle, cfg.n_uav
    got = readable(out, t_kill)
    counts = autopilot_counts((out / "logs" / "sim.log").read_text(errors="replace"), "autopilots closed")
    try:
        sep = min_separation(read_ticks_csv(out / "ticks.csv", partial=True).pos)
    except (OSError, ValueError):
        sep = None
    got |= {"processes_left": len(left),
            "autopilot_ports_bound": _udp_bound([v.bind_base + i for i in range(n)]),
            "autopilots_reporting": len(counts),
            "mode_changes_after_start": sum(c.get("mode_changes", 0) - 1 for c in counts.values()),
            "disarms": sum(c.get("disarms", 0) + c.get("auto_disarms", 0) for c in counts.values()),
            "autopilot_failsafes": sum(c.get("failsafes", 0) for c in counts.values()),
            "rejected": sum(c.get("setpoints_rejected", 0) + c.get("modes_rejected", 0) for c in counts.values()),
            "min_separation_m": sep, "d_min_m": cfg.nmpc.d_min}  # fmt: skip
    ok = (
        got["lag_s"] is not None
        and got["lag_s"] <= LAG_S
        and got["metrics_readable"]
        and not left
        and got["autopilot_ports_bound"] == 0
        and got["autopilots_reporting"] == n
        and got["mode_changes_after_start"] == 0
        and got["disarms"] == 0
        and got["autopilot_failsafes"] == 0
        and got["rejected"] == 0
        and sep is not None
        and sep >= cfg.nmpc.d_min
    )
    return FaultRow(
        fault="launcher killed mid-run over MAVLink (PX4)", command=redo_command(GROUP, quick),
        criterion=f"no process left 10 s after the kill, no autopilot port bound; ticks.csv readable up to <= "
                  f"{LAG_S:g} s before it, metrics.json readable; the dying agents changed no mode, disarmed "
                  "nothing, tripped no failsafe, sent nothing refused; min separation >= d_min",
        measured=got, passed=bool(ok),
        note="the simulated autopilots are the sim process, a child of the launcher: they stop with it, so "
             "the hold after a companion's death is the agent-killed row's")  # fmt: skip


def router_outage_row(quick: bool, work: Path) -> FaultRow:
    """The lab topology's router down for 3 s mid-flight over PX4 (module docstring)."""
    base = free_udp_base(6)
    sets = ["vehicle.backend=mavlink", "vehicle.flavour=px4", f"vehicle.remote_base={base}",
            f"vehicle.bind_base={base + 3}"]  # fmt: skip
    m, rcs, before = outage_run(work / "mavlink-router-outage", sets)
    measured, _ = held_through(m, rcs, before)  # the bus row's numbers; who held each UAV is below
    ag, ap = vehicle_counters(m)
    fs = [((m.get("sim") or {}).get("per_uav") or {}).get(str(i), {}).get("failsafe", {}) for i in range(3)]
    drift = [f.get("worst_drift_m", 0.0) for f in fs if f.get("entries", 0) > 0]
    drift += [a.get("stall_hold_worst_m", 0.0) for a in ag if a.get("stall_holds", 0) > 0]
    held = [
        fs[i].get("entries", 0) > 0 or (i < len(ag) and ag[i].get("stall_holds", 0) > 0) for i in range(3)
    ]
    measured |= {
        "backend_mavlink": int((m.get("vehicle") or {}).get("backend") == "mavlink"),
        "uavs_held": sum(held), "uavs_stall_held": sum(a.get("stall_holds", 0) > 0 for a in ag),
        "worst_drift_m": max(drift) if drift else None,
        "stall_hold_travel_m": max((a.get("stall_hold_travel_m", 0.0) for a in ag if a.get("stall_holds", 0) > 0),
                                   default=None),
        "agent_rejections": sum(a.get("rejections", 0) for a in ag),
        "autopilot_rejected": sum(a.get("setpoints_rejected", 0) + a.get("modes_rejected", 0) for a in ap),
        "agents_reporting": len([a for a in ag if a]),
    }  # fmt: skip
    ok = (
        all(held)
        and measured["worst_drift_m"] is not None
        and measured["worst_drift_m"] <= HOLD_M
        and m.get("ticks_recorded", 0) > before + 20
        and measured["gaps_marked"] >= 1
        and measured["backend_mavlink"] == 1
        and measured["agents_reporting"] == 3
        and measured["agent_rejections"] == 0
        and measured["autopilot_rejected"] == 0
    )
    return FaultRow(
        fault="router outage of 3 s over MAVLink (PX4, lab topology on loopback)", command=redo_command(GROUP, quick),
        criterion=f"every UAV held within {HOLD_M} m (by its agent's stall hold or its autopilot's offboard-loss "
                  "failsafe, from the autopilot's own position); ticks recorded after the outage; metrics.json "
                  "marks the gap (tick_gaps); no refused setpoint or mode request (vehicle.per_uav)",
        measured=measured, passed=bool(ok))  # fmt: skip


def plan_drop_rules(percent: int, family: str) -> str:
    """The nft script dropping ``percent`` % of the TCP packets in and out of namespace b's veth, counted:
    :func:`swarmrt.run.netns.nft_ruleset`'s rules narrowed to TCP (zenoh; MAVLink is UDP)."""
    rules = nft_ruleset(percent, family=family).replace(NFT_TABLE, PLAN_TABLE)
    return rules.replace("numgen random", "meta l4proto tcp numgen random").replace(
        " drop;", " counter drop;"
    )


def _nft(lab, *args: str, stdin: str | None = None) -> str:
    cmd = [*lab.prefix("b"), "nft", *args]
    return subprocess.run(cmd, input=stdin, capture_output=True, text=True, check=True, timeout=30).stdout


def netdrop_row(quick: bool, work: Path) -> FaultRow:
    """UAV 2's zenoh traffic at 40 % real drop, its MAVLink link clean, over PX4 (module docstring)."""
    fault = f"one drone's plan link at {DROP_PERCENT} % real drop over MAVLink (PX4, network namespaces)"
    crit = (f"UAV 2's agent alone in a network namespace whose veth drops {DROP_PERCENT} % of the TCP (zenoh) "
            "packets each way (nftables numgen random), its MAVLink link (UDP) clean; over the other UAVs: "
            f"deadline-miss rate < {MISS_RATE_MAX:g}, formation RMSE of their pairs (t >= {WARMUP_S:g} s) <= "
            f"{FORMATION_RMSE_MAX:g} m, their min separation >= d_min (the bus row's) and the whole swarm's too; "
            "no failsafe of their "
            f"autopilots; the lossy UAV held within {HOLD_M} m where held (a stall hold: of its braking path "
            "and hold point, its travel reported; a failsafe: of its point); nothing refused; packets dropped (the rule's counter)")  # fmt: skip
    why = netns_unavailable()
    if why is not None:
        return skipped_row(fault, redo_command(GROUP, quick), crit, why)
    lossy = 2
    with netns_lab(0) as lab:
        hosts = ["127.0.0.1"] * lossy + [lab.addr("b")]
        cfg = mavlink_config(f"duration_s={QUICK_DURATION_S if quick else DURATION_S}", "sim.startup_timeout_s=60",
                             "supervisor.print_every_s=1.0", "vehicle.url=udpin:0.0.0.0:{port}",
                             f"vehicle.companion_hosts={json.dumps(hosts)}")  # fmt: skip
        try:
            _nft(lab, "-f", "-", stdin=plan_drop_rules(DROP_PERCENT, "netdev"))
            family = "netdev"
        except subprocess.CalledProcessError:  # no netdev egress hook (Linux < 5.16): the inet hooks
            _nft(lab, "-f", "-", stdin=plan_drop_rules(DROP_PERCENT, "inet"))
            family = "inet"
        out = work / "mavlink-netdrop-40"
        rc, timed_out = launch(cfg, out, lab)
        listing = _nft(lab, "list", "table", family, PLAN_TABLE)
    got, verdict = measure(cfg, out)
    m = metrics(out)
    per = (m.get("sim") or {}).get("per_uav") or {}
    fs = [per.get(str(i), {}).get("failsafe", {}) for i in range(cfg.n_uav)]
    _, ap = vehicle_counters(m)
    lossy_ag = (m.get("vehicle") or {}).get("per_uav", {}).get(f"uav{lossy}", {}).get("agent", {})
    got |= {"lossy_stall_holds": lossy_ag.get("stall_holds"), "lossy_stall_hold_worst_m": lossy_ag.get("stall_hold_worst_m"),
            "lossy_stall_hold_travel_m": lossy_ag.get("stall_hold_travel_m"),
            "tcp_packets_dropped": sum(int(x) for x in re.findall(r"counter packets (\d+)", listing)),
            "others_autopilot_failsafes": sum(f.get("entries", 0) for f in fs[:lossy]) if per else None,
            "lossy_autopilot_failsafes": fs[lossy].get("entries") if per else None,
            "lossy_hold_drift_m": fs[lossy].get("worst_drift_m") if per else None,
            "autopilot_rejected": sum(a.get("setpoints_rejected", 0) + a.get("modes_rejected", 0) for a in ap),
            "autopilots_reporting": len(ap), "launcher_rc": rc, "timed_out": int(timed_out)}  # fmt: skip
    held = got["lossy_autopilot_failsafes"] == 0 or (got["lossy_hold_drift_m"] or 0.0) <= HOLD_M
    held = held and (got["lossy_stall_hold_worst_m"] or 0.0) <= HOLD_M  # its final report may be lost
    got["safety_ok"] = int(
        apart(got, cfg.nmpc.d_min) and not got["others_autopilot_failsafes"] and not got["autopilot_rejected"]
    )
    ok = (
        passes(got, cfg.nmpc.d_min)  # the whole swarm's separation too, the lossy UAV's pairs included
        and got["others_autopilot_failsafes"] == 0
        and got["lossy_autopilot_failsafes"] is not None
        and held
        and got["autopilot_rejected"] == 0
        and got["autopilots_reporting"] == cfg.n_uav
        and got["tcp_packets_dropped"] > 0
    )
    return FaultRow(fault=fault, command=redo_command(GROUP, quick), criterion=crit, measured=got, passed=bool(ok),
                    note=f"run {out}: {verdict}; launcher rc {rc}; nft {family}")  # fmt: skip


def mavlink_net_rows(quick: bool, work: Path) -> list[FaultRow]:
    return [launcher_killed_row(quick, work), router_outage_row(quick, work), netdrop_row(quick, work)]
