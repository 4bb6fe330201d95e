"""MAVLink rows of ``swarmrt eval faults`` (group ``mavlink``): the field-safety rows with the agents flying
simulated PX4 autopilots over MAVLink (``vehicle.backend: mavlink``, ``deploy/configs/mavlink-px4.yaml``: 3 UAVs,
triangle on a circle at 2 m/s, 10 % loss and 50 ms delay on the plan links; realtime; all kills SIGKILL).

* agent killed (PX4): UAV 2's agent at sim time 3 s. Its autopilot gets no setpoint for ``COM_OF_LOSS_T``
  (1 s), leaves OFFBOARD for its offboard-loss failsafe (``COM_OBL_RC_ACT`` 0: Hold) and must hold within
  0.5 m of where the failsafe engaged: ``worst_drift_m`` from the sim's report (the autopilot's own 100 Hz
  truth) and ``drift_ticks_m`` from ticks.csv (max distance from UAV 2's position one tick after kill +
  ``COM_OF_LOSS_T``); exactly one failsafe, on UAV 2 only; the neighbours keep >= d_min.
* agent killed (ArduPilot): the same kill with ArduPilot GUIDED autopilots (``deploy/configs/mavlink-ardupilot.yaml``).
  GUIDED has no companion-loss failsafe: the autopilot keeps the last position target and flies the last
  velocity and acceleration targets until ``GUID_TIMEOUT`` (ArduCopter's default 3 s; the deploy config has
  the agents write ``vehicle.guid_timeout_s`` = 0.5 s before take-off), then returns to that position target
  and stays. Measured from ticks.csv: ``excursion_m``, how far UAV 2 got from where it was at the kill, and
  ``hold_m``, its distance from there over the run's last 2 s; criterion: exactly one GUIDED timeout, on UAV 2,
  ``hold_m`` <= 0.5 m, min separation >= d_min (``excursion_m`` is reported: PX4's row runs on as far, ~1.9 m
  at 2 m/s, flying its last setpoint for COM_OF_LOSS_T).
* agent restarted (PX4): UAV 2's agent SIGKILLed at sim time 3 s and restarted by the launcher
  (``launch.restart: on-failure``, 0.5 s). Its autopilot holds in the offboard-loss failsafe meanwhile; the new
  agent finds the vehicle in the air, streams its current position, takes OFFBOARD back (never flying to the
  start position) and rejoins. Criterion: the new agent took over in the air (its log); UAV 2 within 0.5 m of
  where its autopilot's failsafe engaged until the new agent's OFFBOARD (both times from the sim's log;
  ``drift_while_held_m`` over ticks.csv);
  the formation error (RMS over pairs) <= 0.10 m from at most 5 s after the restart on (the bus restart row's
  criterion); min separation >= d_min over the run; the launcher exits 0.
* sim killed (PX4): the sim process (the autopilots and the swarm clock) SIGKILLed at sim time 3 s; every
  agent must publish ``AgentStatus.vehicle_lost`` within 1 s (wall time at a bus tap) and send no setpoint
  after it. The setpoints are counted where they go: right after the kill this row binds the dead
  autopilots' UDP ports (``vehicle.bind_base + i``) and parses every datagram the agents send there until 3 s
  after the kill; every agent's 1 Hz HEARTBEAT must arrive there too (the count is live, not an empty socket).
* sim frozen (PX4): the sim process SIGSTOPped for 2 s at sim time 3 s (silent, but its sockets and zenoh
  session stay open), then SIGCONTed: every agent must publish ``vehicle_lost`` within 1 s, send no setpoint
  while lost (the agent's own count, and every setpoint it sent reached its autopilot), and command again
  after; neighbours >= d_min. The autopilots, frozen past ``COM_OF_LOSS_T``, fail safe to Hold when they
  resume and stay there (counted, not a criterion: that is PX4's rule).
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from swarmrt.config import RunConfig, load_config
from swarmrt.evaluation.faults.procs import BASE, LiveRun, Tap, kill_agent
from swarmrt.evaluation.faults.rows import FaultRow, redo_command
from swarmrt.metrics import formation_errors
from swarmrt.run.launch import free_udp_range
from swarmrt.run.runlog import read_ticks_csv

PX4, ARDUPILOT = "deploy/configs/mavlink-px4.yaml", "deploy/configs/mavlink-ardupilot.yaml"
_ROOT = Path(__file__).resolve().parents[3]
KILL_AT_S, HOLD_M, COM_OF_LOSS_T, REPORT_S, FREEZE_S = 3.0, 0.5, 1.0, 1.0, 2.0
GUID_TIMEOUT_S = 3.0  # the simulated ArduPilot's default GUID_TIMEOUT (ArduCopter's)
REJOIN_M, REJOIN_S = 0.10, 5.0  # the bus restart row's criterion (swarmrt/evaluation/faults/kills.py)
SETTLE_S = 2.0  # the ArduPilot row judges the hold over the run's last seconds


def free_udp_base(n: int) -> int:
    """A port p with p .. p+n-1 free for UDP on 127.0.0.1 (UAV i's autopilot uses base + i): the launcher's
    :func:`swarmrt.run.launch.free_udp_range`, drawn below the ephemeral range (swarmrt/ports.py)."""
    return free_udp_range(n)


def mavlink_config(*overrides: str, n: int = 3, deploy: str = PX4) -> RunConfig:
    """A MAVLink deploy config (PX4 by default) with free autopilot ports (remote and bind bases) and the fault
    rows' limits."""
    return load_config(_ROOT / deploy, mavlink_sets(*overrides, n=n))


def mavlink_sets(*overrides: str, n: int = 3) -> list[str]:
    """The fault rows' overrides (:data:`BASE`) with free autopilot ports for ``n`` UAVs, then ``overrides``."""
    base = free_udp_base(2 * n)  # one range: the remote and the bind ports never overlap
    return [*BASE, f"vehicle.remote_base={base}", f"vehicle.bind_base={base + n}", *overrides]


def _kill_agent2(cfg: RunConfig, out: Path) -> float:
    """Fly ``cfg`` into ``out``, SIGKILL UAV 2's agent at sim time 3 s, let the rest finish; the kill's sim time."""
    with LiveRun(cfg, out) as run:
        tap = Tap(run.launcher, cfg)
        try:
            t_kill, _ = kill_agent(run, tap, "agent2", KILL_AT_S, False)
        finally:
            tap.close()
        for c in run.launcher.children:
            if c.name in ("sim", "agent0", "agent1"):
                c.proc.wait(timeout=120)
        run.child("supervisor").proc.wait(timeout=60)
    return t_kill


def agent_killed_row(quick: bool, work: Path) -> FaultRow:
    """UAV 2's agent SIGKILLed at sim time 3 s: its PX4 autopilot holds (offboard-loss failsafe) within 0.5 m."""
    cfg, out = mavlink_config(f"duration_s={8.0 if quick else 12.0:g}"), work / "mavlink-agent-killed"
    t_kill = _kill_agent2(cfg, out)
    m = json.loads((out / "metrics.json").read_text())
    fs = {int(u): v["failsafe"] for u, v in m["sim"]["per_uav"].items()}
    ticks = read_ticks_csv(out / "ticks.csv")
    k = np.rint(ticks.t / cfg.nmpc.dt).astype(int)
    p = ticks.pos[k > round((t_kill + COM_OF_LOSS_T) / cfg.nmpc.dt), 2]
    drift_ticks = float(np.linalg.norm(p - p[0], axis=1).max()) if len(p) else None
    measured = {"t_kill_s": t_kill, "failsafes_uav2": fs[2]["entries"],
                "failsafes_others": fs[0]["entries"] + fs[1]["entries"], "failsafe_time_s": fs[2]["time_s"],
                "worst_drift_m": fs[2]["worst_drift_m"], "drift_ticks_m": drift_ticks,
                "min_separation_m": m["min_separation_m"], "d_min_m": cfg.nmpc.d_min}  # fmt: skip
    ok = (
        fs[2]["entries"] == 1
        and measured["failsafes_others"] == 0
        and fs[2]["worst_drift_m"] <= HOLD_M
        and drift_ticks is not None
        and drift_ticks <= HOLD_M
        and m["min_separation_m"] >= cfg.nmpc.d_min
    )
    return FaultRow(
        fault="agent killed over MAVLink (PX4)", command=redo_command("mavlink", quick),
        criterion=f"UAV 2's autopilot enters its offboard-loss failsafe once and holds within {HOLD_M} m; no "
                  "other failsafe; min separation >= d_min",
        measured=measured, passed=bool(ok))  # fmt: skip


def agent_killed_ardupilot_row(quick: bool, work: Path, *overrides: str) -> FaultRow:
    """UAV 2's agent SIGKILLed at sim time 3 s over ArduPilot GUIDED: how far UAV 2 gets (module docstring)."""
    dur = (
        8.0 if quick else 14.0
    )  # past the kill + GUID_TIMEOUT (0.5 s; 3 s by default) with time to see it stop
    cfg = mavlink_config(f"duration_s={dur:g}", *overrides, deploy=ARDUPILOT)
    out = work / "mavlink-ardupilot-agent-killed"
    t_kill = _kill_agent2(cfg, out)
    m = json.loads((out / "metrics.json").read_text())
    ap = {int(k[3:]): v.get("autopilot", {}) for k, v in m["vehicle"]["per_uav"].items()}
    timeout = cfg.vehicle.guid_timeout_s or GUID_TIMEOUT_S
    ticks = read_ticks_csv(out / "ticks.csv")
    k = np.rint(ticks.t / cfg.nmpc.dt).astype(int)
    p2 = ticks.pos[k >= round(t_kill / cfg.nmpc.dt), 2]  # UAV 2 from the kill on
    dist = np.linalg.norm(p2 - p2[0], axis=1) if len(p2) else np.array([np.nan])
    last = ticks.t[k >= round(t_kill / cfg.nmpc.dt)] > ticks.t[-1] - SETTLE_S
    measured = {"t_kill_s": t_kill, "guid_timeout_s": timeout, "excursion_m": float(dist.max()),
                "hold_m": float(dist[last].max()) if last.any() else None,
                "guided_timeouts_uav2": ap.get(2, {}).get("guided_timeouts"),
                "guided_timeouts_others": sum(ap.get(u, {}).get("guided_timeouts", 0) for u in (0, 1)),
                "failsafes": sum(v.get("failsafes", 0) for v in ap.values()),
                "min_separation_m": m["min_separation_m"], "d_min_m": cfg.nmpc.d_min}  # fmt: skip
    ok = (
        measured["hold_m"] is not None
        and measured["hold_m"] <= HOLD_M
        and measured["guided_timeouts_uav2"] == 1
        and measured["guided_timeouts_others"] == 0
        and m["min_separation_m"] >= cfg.nmpc.d_min
    )
    return FaultRow(
        fault="agent killed over MAVLink (ArduPilot GUIDED)", command=redo_command("mavlink", quick),
        criterion=f"UAV 2's autopilot times its targets out once and holds within {HOLD_M} m of where UAV 2 was at "
                  f"the kill (the last {SETTLE_S:g} s); no other UAV times out; min separation >= d_min",
        measured=measured, passed=bool(ok),
        note=f"excursion_m: how far UAV 2 ran on first, flying the last velocity target for GUID_TIMEOUT "
             f"({timeout:g} s here; vehicle.guid_timeout_s) and stopping from cruise speed")  # fmt: skip


def _hold_window(sim_log: str, uav: int) -> tuple[float | None, float | None]:
    """Sim times [s] of UAV ``uav``'s offboard-loss failsafe and of its next OFFBOARD entry, from the sim's log."""
    fs = re.search(rf"t=([\d.]+) \S+ +sim\.mavlink\.autopilot sim: uav{uav}: offboard lost", sim_log)
    if fs is None:
        return None, None
    back = re.search(rf"t=([\d.]+) \S+ +sim\.mavlink\.autopilot sim: uav{uav}: mode \S+ -> OFFBOARD",
                     sim_log[fs.end():])  # fmt: skip
    return float(fs[1]), (float(back[1]) if back else None)


def agent_restarted_row(quick: bool, work: Path) -> FaultRow:
    """UAV 2's agent SIGKILLed at sim time 3 s and restarted over PX4: takes over in the air, rejoins."""
    dur = 13.0 if quick else 18.0  # the restart at ~3.6 s, the take-over ~2 s later, 5 s to rejoin
    sets = [f"duration_s={dur:g}", "launch.restart=on-failure", "launch.restart_delay_s=0.5"]
    cfg, out = mavlink_config(*sets), work / "mavlink-agent-restarted"
    with LiveRun(cfg, out, managed=True) as run:
        tap = Tap(run.launcher, cfg)
        try:
            t_kill, t_restart = kill_agent(run, tap, "agent2", KILL_AT_S, True)
            rc = run.join(180)
        finally:
            tap.close()
    m = json.loads((out / "metrics.json").read_text())
    log2 = (out / "logs" / "agent2.log").read_text(errors="replace")
    took_over = "took over in the air" in log2
    ticks = read_ticks_csv(out / "ticks.csv")
    d_ref = cfg.build_scenario().reference.d_ref()
    err = np.sqrt(np.mean(formation_errors(ticks.pos, None, d_ref) ** 2, axis=1))
    t_fs, t_back = _hold_window((out / "logs" / "sim.log").read_text(errors="replace"), 2)
    t_from = t_back if t_back is not None else np.inf  # rejoin timed from the new agent's OFFBOARD (kills.py)
    bad = np.nonzero((ticks.t >= t_from) & (err > REJOIN_M))[0]
    t_ok = t_from if not len(bad) else (float(ticks.t[bad[-1] + 1]) if bad[-1] + 1 < len(err) else None)
    t_ok = None if t_ok is None or not np.isfinite(t_ok) else t_ok
    held = ticks.pos[(ticks.t > (t_fs or np.inf)) & (ticks.t <= (t_back or np.inf)), 2]
    drift = float(np.linalg.norm(held - held[0], axis=1).max()) if len(held) else None
    measured = {"t_kill_s": t_kill, "t_restart_s": t_restart, "t_failsafe_s": t_fs, "t_offboard_again_s": t_back,
                "took_over_in_air": took_over,
                "drift_while_held_m": drift, "rejoin_s": None if t_ok is None else t_ok - t_back,
                "boot_s": None if t_back is None else t_back - t_restart,
                "rejoin_from_restart_s": None if t_ok is None else t_ok - t_restart,
                "min_separation_m": m["min_separation_m"], "d_min_m": cfg.nmpc.d_min, "launcher_rc": rc,
                "restarts": run.child("agent2").restarts}  # fmt: skip
    ok = (
        took_over
        and drift is not None
        and drift <= HOLD_M
        and measured["rejoin_s"] is not None
        and measured["rejoin_s"] <= REJOIN_S
        and m["min_separation_m"] >= cfg.nmpc.d_min
        and rc == 0
    )
    return FaultRow(
        fault="agent killed and restarted over MAVLink (PX4)", command=redo_command("mavlink", quick),
        criterion=f"the autopilot holds within {HOLD_M} m until the new agent's OFFBOARD; it takes over in the air "
                  f"(never flies to the start); formation error <= {REJOIN_M} m within {REJOIN_S:g} s of its "
                  "OFFBOARD; min separation >= d_min; exit 0",
        measured=measured, passed=bool(ok))  # fmt: skip


def _listen(ports: list[int]) -> list[socket.socket]:
    socks = []
    for p in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", p))
        s.setblocking(False)
        socks.append(s)
    return socks


def _setpoints(socks: list[socket.socket], parsers, got: list[tuple[int, float]], hbs: set[int]) -> None:
    """Every SET_POSITION_TARGET_LOCAL_NED waiting on UAV i's socket, as (i, wall time) into ``got``; the UAVs
    whose agent's HEARTBEAT arrived into ``hbs`` (the proof that the agents' traffic reaches these sockets)."""
    for i, s in enumerate(socks):
        while True:
            try:
                data = s.recv(4096)
            except BlockingIOError:
                break
            for msg in parsers[i].parse_buffer(data) or []:
                if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                    got.append((i, time.monotonic()))
                elif msg.get_type() == "HEARTBEAT" and msg.type == mav.MAV_TYPE_ONBOARD_CONTROLLER:
                    hbs.add(i)


def sim_killed_row(quick: bool, work: Path) -> FaultRow:
    """The sim (the autopilots) SIGKILLed at sim time 3 s: vehicle_lost within 1 s, no setpoint after it."""
    cfg, out = mavlink_config("duration_s=30"), work / "mavlink-sim-killed"
    n, got, hbs = cfg.n_uav, [], set()
    with LiveRun(cfg, out) as run:
        tap = Tap(run.launcher, cfg)
        socks = []
        try:
            tap.wait_sim_time(KILL_AT_S, 120)
            t_kill = time.monotonic()
            sim = run.child("sim").proc
            sim.kill()
            sim.wait(5)
            socks = _listen([cfg.vehicle.bind_base + i for i in range(n)])  # the dead autopilots' addresses
            parsers = [mav.MAVLink(None) for _ in range(n)]
            for p in parsers:
                p.robust_parsing = True
            while time.monotonic() < t_kill + 3.0:
                tap.poll()
                _setpoints(socks, parsers, got, hbs)
                time.sleep(0.01)
        finally:
            for s in socks:
                s.close()
            tap.close()
    lat = [tap.lost_at[u] - t_kill if u in tap.lost_at else None for u in range(n)]
    after = sum(1 for u, t in got if u in tap.lost_at and t > tap.lost_at[u])
    worst = None if None in lat else max(lat)
    return FaultRow(
        fault="sim (autopilots) killed over MAVLink (PX4)", command=redo_command("mavlink", quick),
        criterion=f"every agent publishes vehicle_lost within {REPORT_S:g} s of the kill and sends no setpoint "
                  "after it (counted at the dead autopilots' UDP ports)",
        measured={"worst_report_latency_s": worst, "agents_reporting": sum(x is not None for x in lat),
                  "setpoints_after_report": after, "setpoints_before_report": len(got) - after,
                  "agents_heard_at_ports": len(hbs)},
        passed=worst is not None and worst <= REPORT_S and after == 0 and len(hbs) == n)  # fmt: skip


def sim_frozen_row(quick: bool, work: Path) -> FaultRow:
    """The sim process (autopilots and swarm clock) SIGSTOPped for 2 s at sim time 3 s, then SIGCONTed: every
    agent reports vehicle_lost within 1 s, sends no setpoint while lost, commands again after; neighbours safe."""
    cfg, out = mavlink_config(f"duration_s={8.0 if quick else 12.0:g}"), work / "mavlink-sim-frozen"
    with LiveRun(cfg, out) as run:
        tap = Tap(run.launcher, cfg)
        try:
            tap.wait_sim_time(KILL_AT_S, 120)
            sim = run.child("sim").proc
            t_stop = time.monotonic()
            os.kill(sim.pid, signal.SIGSTOP)
            try:
                while time.monotonic() < t_stop + FREEZE_S:
                    tap.poll()
                    time.sleep(0.01)
            finally:
                os.kill(sim.pid, signal.SIGCONT)
        finally:
            tap.close()
        for c in run.launcher.children:
            c.proc.wait(timeout=120)
    m = json.loads((out / "metrics.json").read_text())
    n = cfg.n_uav
    lat = [tap.lost_at[u] - t_stop if u in tap.lost_at else None for u in range(n)]
    lost = [m["per_uav"][str(u)]["vehicle_lost"] for u in range(n)]
    veh = [m["vehicle"]["per_uav"][f"uav{u}"] for u in range(n)]
    worst = None if None in lat else max(lat)
    measured = {"worst_report_latency_s": worst, "agents_reporting": sum(x is not None for x in lat),
                "setpoints_while_lost": sum(x["setpoints_sent"] for x in lost),
                "agents_back": sum(1 for x in lost if x["events"] == 1 and x["time_s"] < FREEZE_S + 0.5),
                "undelivered_setpoints": sum(v["agent"]["setpoints_total"] - v["autopilot"]["setpoints"] for v in veh),
                "autopilot_failsafes": sum(v["autopilot"]["failsafes"] for v in veh),
                "min_separation_m": m["min_separation_m"], "d_min_m": cfg.nmpc.d_min}  # fmt: skip
    ok = (
        worst is not None
        and worst <= REPORT_S
        and measured["setpoints_while_lost"] == 0
        and measured["undelivered_setpoints"] == 0
        and measured["agents_back"] == n
        and m["min_separation_m"] >= cfg.nmpc.d_min
    )
    return FaultRow(
        fault=f"sim (autopilots) frozen {FREEZE_S:g} s over MAVLink (PX4)", command=redo_command("mavlink", quick),
        criterion=f"every agent publishes vehicle_lost within {REPORT_S:g} s, sends no setpoint while lost (its "
                  "count; every setpoint it sent reached its autopilot), commands again after; min separation "
                  ">= d_min", measured=measured, passed=bool(ok),
        note="a freeze longer than COM_OF_LOSS_T: each autopilot fails safe to Hold at once when it resumes and "
             "stays there (PX4 leaves Hold only on a mode request; the agents do not re-request OFFBOARD)")  # fmt: skip


def mavlink_rows(quick: bool, work: Path) -> list[FaultRow]:
    return [agent_killed_row(quick, work), agent_killed_ardupilot_row(quick, work), agent_restarted_row(quick, work),
            sim_killed_row(quick, work), sim_frozen_row(quick, work)]  # fmt: skip
