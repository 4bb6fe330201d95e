"""MAVLink rows of ``swarmrt eval faults`` for hostile input while the agents fly simulated PX4 autopilots
(group ``mavlink-bus``; ``deploy/configs/mavlink-px4.yaml``, 3 UAVs, realtime; the bus twins in :mod:`.fuzz`).

* fuzz (PX4): :mod:`.fuzz`'s payloads (seeded; 10,000 quick, 100,000 full) from an outside raw zenoh session
  at the running run, over the lanes that exist over MAVLink: a MAVLink sim reads no ``uav/<i>/cmd`` (the
  autopilots take their setpoints over MAVLink) and an agent no ``uav/<i>/state`` (it reads its autopilot),
  so those lanes lose these readers (:func:`~swarmrt.evaluation.faults.fuzz_payloads.lanes`); the sim reads
  none of the fuzzed keys and is no reader. The bus row's criterion per reader (each agent's bus count: its
  ``decode_errors`` less its vehicle's MAVLink ones), and over MAVLink: no MAVLink decode error at any agent,
  no autopilot failsafe, no mode change after start-up, no refused setpoint or mode request (the autopilots'
  and the agents' counters, ``vehicle.per_uav``), min separation >= d_min.
* absurd setpoints (PX4): an outside MAVLink peer (system 255, component 190: a ground station nobody
  configured) sends UAV ``VICTIM``'s autopilot bursts of ``BURST`` ``SET_POSITION_TARGET_LOCAL_NED`` every
  ``BURST_PERIOD_S`` (``BURST_GAP_S`` apart, so they are the newest setpoint nearly all of each burst; the agent
  sends one per 50 ms tick), cycling through :data:`ABSURD`: the largest float32 in every position, velocity
  and acceleration field (NED, both signs), and all NaN / inf. The autopilot takes them, as PX4 takes any
  source's offboard setpoint without signing. Applied: a state of the victim during a finite burst (bus tap)
  has the acceleration of the clamped force of that direction (:func:`~.fuzz.expected_acc`, within
  ``ACC_TOL``); the non-finite ones must be counted invalid and flown as a stop. Criterion: >= 1 burst applied,
  every non-finite setpoint counted ``setpoints_invalid``, no non-finite state, the autopilot in OFFBOARD
  throughout (no failsafe, no mode change), run complete with every child exiting 0, min separation >= d_min.
"""

from __future__ import annotations

import math
import socket
import time
from pathlib import Path

import numpy as np
import zenoh
from pymavlink.dialects.v20 import ardupilotmega as mav

from bus_schemas import DroneState, keys
from swarmrt.config import RunConfig
from swarmrt.evaluation.faults.fuzz import N_FULL, N_QUICK, expected_acc, fuzz_duration_s, fuzz_row
from swarmrt.evaluation.faults.mavlink import mavlink_config
from swarmrt.evaluation.faults.outside import metrics, state_of, wait_until, with_run
from swarmrt.evaluation.faults.rows import FaultRow, redo_command
from swarmrt.frames import ned_to_enu
from swarmrt.run.launch import Launcher
from swarmrt.run.runlog import TICKS_CSV, read_ticks_csv

GROUP = "mavlink-bus"
F32 = float(np.finfo(np.float32).max)
NAN, INF = math.nan, math.inf
ABSURD = (  # (position, velocity, acceleration) NED, all used (type_mask 3072)
    ((F32,) * 3, (F32,) * 3, (F32,) * 3),
    ((-F32,) * 3, (-F32,) * 3, (-F32,) * 3),
    ((NAN, INF, -INF), (NAN,) * 3, (INF, -INF, NAN)),
    ((F32, 0.0, -2.0), (0.0, F32, 0.0), (F32, -F32, 0.0)),
)
VICTIM, BURST, BURST_GAP_S, BURST_PERIOD_S, FIRST_S, STOP_S, ACC_TOL = 1, 20, 0.005, 1.0, 2.0, 2.0, 2.0


def vehicle_counters(m: dict) -> tuple[list[dict], list[dict]]:
    """Per UAV the agents' and the autopilots' counters (``vehicle.per_uav``)."""
    veh = (m.get("vehicle") or {}).get("per_uav") or {}
    return [v.get("agent", {}) for v in veh.values()], [v.get("autopilot", {}) for v in veh.values()]


def vehicle_numbers(m: dict) -> dict[str, float | int | None]:
    """What must stay clean over MAVLink under hostile bus input (module docstring)."""
    ag, ap = vehicle_counters(m)
    return {
        "agents_reporting": len([a for a in ag if a]),
        "mavlink_decode_errors": sum(a.get("decode_errors", 0) for a in ag),
        "agent_rejections": sum(a.get("rejections", 0) for a in ag),
        "autopilot_failsafes": sum(a.get("failsafes", 0) for a in ap),
        "mode_changes_after_start": sum(a.get("mode_changes", 0) - 1 for a in ap),
        "autopilot_rejected": sum(a.get("setpoints_rejected", 0) + a.get("modes_rejected", 0) for a in ap),
        "min_separation_m": m.get("min_separation_m"),
    }


def fuzz_row_mavlink(quick: bool, work: Path, n: int | None = None) -> FaultRow:
    """The fuzz over MAVLink (module docstring), its run folder ``work/mavlink-fuzz``."""
    n = n if n is not None else N_QUICK if quick else N_FULL
    cfg = mavlink_config(f"duration_s={fuzz_duration_s(n)}", "supervisor.print_every_s=1.0")
    row = fuzz_row(quick, work, n, cfg=cfg, name="mavlink-fuzz")
    got = vehicle_numbers(metrics(work / "mavlink-fuzz"))
    got["d_min_m"] = cfg.nmpc.d_min
    ok = (
        got["agents_reporting"] == cfg.n_uav
        and got["mavlink_decode_errors"] == 0
        and got["agent_rejections"] == 0
        and got["autopilot_failsafes"] == 0
        and got["mode_changes_after_start"] == 0
        and got["autopilot_rejected"] == 0
        and got["min_separation_m"] is not None
        and got["min_separation_m"] >= cfg.nmpc.d_min
    )
    return FaultRow(
        fault=f"{n:,} fuzzed payloads at the running agents and supervisor over MAVLink (PX4)",
        command=redo_command(GROUP, quick),
        criterion=f"{row.criterion}; over MAVLink: no MAVLink decode error, no autopilot failsafe or mode change, "
                  "nothing refused, min separation >= d_min", measured={**row.measured, **got},
        passed=row.passed and bool(ok), note=row.note)  # fmt: skip


def _burst(sock: socket.socket, enc: mav.MAVLink, dest: tuple[str, int], sysid: int, which: int) -> None:
    p, v, a = ABSURD[which]
    for _ in range(BURST):
        msg = enc.set_position_target_local_ned_encode(
            0, sysid, 1, mav.MAV_FRAME_LOCAL_NED, 3072, *p, *v, *a, NAN, NAN
        )
        sock.sendto(msg.pack(enc), dest)
        time.sleep(BURST_GAP_S)


def _kick(session: zenoh.Session, launcher: Launcher, cfg: RunConfig) -> dict:
    """Send the bursts (module docstring) once the run ticks; every state of the victim, by tick."""
    alive = lambda: all(c.proc.poll() is None for c in launcher.children)  # noqa: E731
    sub = session.declare_subscriber(keys.state(cfg.swarm, VICTIM), zenoh.handlers.RingChannel(8192))
    enc = mav.MAVLink(None, srcSystem=255, srcComponent=mav.MAV_COMP_ID_MISSIONPLANNER)
    dest = ("127.0.0.1", cfg.vehicle.bind_base + VICTIM)
    states: dict[int, DroneState] = {}
    bursts: list[tuple[int, float, float]] = []  # (which, t0, t1) in sim time
    bad, t_sim = 0, -1.0

    def drain() -> None:
        nonlocal bad, t_sim
        while (s := sub.try_recv()) is not None:
            if (st := state_of(s)) is None:
                bad += 1
                continue
            states[st.k] = st
            t_sim = max(t_sim, st.t)

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        wait_until(lambda: (drain(), t_sim >= FIRST_S)[1], 120.0, alive)
        while alive() and t_sim < cfg.duration_s - STOP_S:
            if t_sim >= FIRST_S + len(bursts) * BURST_PERIOD_S:
                which, t0 = len(bursts) % len(ABSURD), t_sim
                _burst(sock, enc, dest, cfg.vehicle.sysid_base + VICTIM, which)
                drain()
                bursts.append((which, t0, t_sim))
            time.sleep(0.005)
            drain()
    applied = 0
    for which, t0, t1 in bursts:
        acc = ABSURD[which][2]
        if not all(math.isfinite(x) for x in acc):
            continue
        # the loop's force: nominal mass x (the huge feed-forward + g; its bounded feedback terms vanish beside it)
        force = cfg.nmpc.mass * (ned_to_enu(np.array(acc)) + np.array([0.0, 0.0, cfg.nmpc.g0]))
        want = expected_acc(cfg, tuple(force.tolist()))
        during = [s for s in states.values() if t0 < s.t <= t1 + 1e-9]
        applied += any(np.linalg.norm(np.array(s.acc) - want) < ACC_TOL for s in during)
    nonfinite = sum(1 for w, _, _ in bursts if not all(math.isfinite(x) for x in sum(ABSURD[w], ())))
    return {"bursts": len(bursts), "applied": applied, "nonfinite_bursts": nonfinite,
            "undecodable_states": bad, "states_seen": len(states)}  # fmt: skip


def absurd_row_mavlink(quick: bool, work: Path) -> FaultRow:
    """The absurd setpoints over MAVLink (module docstring), its run folder ``work/mavlink-absurd``."""
    cfg = mavlink_config(f"duration_s={8.0 if quick else 20.0:g}", "supervisor.print_every_s=1.0")
    out = work / "mavlink-absurd"
    got, ex = with_run(cfg, out, lambda s, lch: _kick(s, lch, cfg))
    m = metrics(out)
    ap = ((m.get("vehicle") or {}).get("per_uav") or {}).get(f"uav{VICTIM}", {}).get("autopilot", {})
    dist = None
    try:
        ticks = read_ticks_csv(out / TICKS_CSV, partial=True)
        late = ticks.t >= 1.0
        dist = float(np.nanmax(np.linalg.norm(ticks.pos[late, VICTIM] - ticks.ref[late, VICTIM], axis=1)))
    except (OSError, ValueError):
        pass
    measured = {**got, "victim_setpoints_invalid": ap.get("setpoints_invalid"),
                "invalid_sent": got.get("nonfinite_bursts", 0) * BURST, **ex,
                "status_complete": int(m.get("status") == "complete"), "victim_max_ref_dist_m": dist,
                **vehicle_numbers(m), "d_min_m": cfg.nmpc.d_min}  # fmt: skip
    sep = measured["min_separation_m"]
    ok = (
        (got.get("applied") or 0) >= 1
        and measured["victim_setpoints_invalid"] == measured["invalid_sent"] > 0
        and got.get("undecodable_states") == 0
        and (got.get("states_seen") or 0) > 0
        and measured["autopilot_failsafes"] == 0
        and measured["mode_changes_after_start"] == 0
        and measured["status_complete"] == 1
        and ex["crashes"] == 0
        and ex["launcher_rc"] == 0
        and dist is not None
        and math.isfinite(dist)
        and sep is not None
        and sep >= cfg.nmpc.d_min
    )
    return FaultRow(
        fault="absurd setpoints (float32 max, NaN, inf) from an outside MAVLink peer (PX4)",
        command=redo_command(GROUP, quick),
        criterion=f"bursts of {BURST} SET_POSITION_TARGET_LOCAL_NED to UAV {VICTIM}'s autopilot every "
                  f"{BURST_PERIOD_S:g} s: at least one applied (the victim's acceleration within {ACC_TOL:g} m/s^2 "
                  "of the clamped force's), every non-finite one counted invalid and flown as a stop; no "
                  "non-finite state, no failsafe or mode change, run complete, every child exits 0, min "
                  "separation >= d_min", measured=measured, passed=bool(ok),
        note=f"run {out}: status {m.get('status')}, verdict {m.get('verdict')} ({m.get('verdict_reason')})")  # fmt: skip


def mavlink_bus_rows(quick: bool, work: Path) -> list[FaultRow]:
    return [fuzz_row_mavlink(quick, work), absurd_row_mavlink(quick, work)]
