"""MAVLink rows of ``swarmrt eval faults`` for the parts of the swarm that are not the vehicle link: the
supervisor, and the plan links between the agents (group ``mavlink-links``, PX4 deploy config, realtime).

* supervisor killed (PX4): the supervisor (the ground station's recorder, not in the control loop) SIGKILLed at
  sim time 4 s. The flight must not notice: no autopilot failsafe and no mode change after start-up (the
  simulated autopilots' own counters, in the sim's last log line ``done at tick N: uav0 {...}``, since nobody
  records the sim's report any more), the sim and every agent exit 0, the run to its last tick; and the folder
  is readable up to <= 2 s of sim time before the kill (the bus row's criterion).
* plan loss 40 % (PX4): every plan link drops 40 % (emulated, seeded; the deploy config's 50 ms delay kept) for
  the whole run: formation RMSE <= 0.10 m and min separation >= d_min, no autopilot failsafe. The real-drop
  row (nftables in network namespaces, ``netdrop``) runs on the bus backend; what differs over MAVLink is only
  the vehicle, which this row keeps in the loop.
"""

from __future__ import annotations

import ast
import json
import re
import time
from pathlib import Path

from swarmrt.evaluation.faults.mavlink import mavlink_config
from swarmrt.evaluation.faults.procs import LiveRun, Tap, readable, run_pids
from swarmrt.evaluation.faults.rows import FaultRow, redo_command

KILL_AT_S, LAG_S, LOSS = 4.0, 2.0, 0.4


def autopilot_counts(sim_log: str, head: str = r"done at tick \d+") -> dict[int, dict[str, float]]:
    """Each simulated autopilot's counters from the sim's ``done at tick N: uav0 {...}; uav1 {...}`` line (or
    the line starting ``head``, e.g. ``autopilots closed``: the counters after the fleet stopped)."""
    line = re.search(rf"{head}: (.*)$", sim_log, re.M)
    if line is None:
        return {}
    return {int(u): ast.literal_eval(d) for u, d in re.findall(r"uav(\d+) (\{[^}]*\})", line[1])}


def supervisor_killed_row(quick: bool, work: Path) -> FaultRow:
    """The supervisor SIGKILLed at sim time 4 s over PX4: the flight goes on untouched, the folder readable."""
    cfg, out = mavlink_config(f"duration_s={8.0 if quick else 12.0:g}"), work / "mavlink-supervisor-killed"
    with LiveRun(cfg, out) as run:
        tap = Tap(run.launcher, cfg)
        try:
            tap.wait_sim_time(KILL_AT_S, 120)
            t_kill = tap.poll()
            run.child("supervisor").proc.kill()
            got = readable(out, t_kill)
        finally:
            tap.close()
        rcs = {c.name: c.proc.wait(timeout=120) for c in run.launcher.children if c.name != "supervisor"}
    time.sleep(0.5)
    counts = autopilot_counts((out / "logs" / "sim.log").read_text(errors="replace"))
    got |= {"nonzero_exits": sum(1 for v in rcs.values() if v != 0), "autopilots_reporting": len(counts),
            "autopilot_failsafes": sum(c.get("failsafes", 0) for c in counts.values()),
            "mode_changes_after_start": sum(c.get("mode_changes", 0) - 1 for c in counts.values()),
            "processes_left": len(run_pids(str(out)))}  # fmt: skip
    ok = (
        got["lag_s"] is not None
        and got["lag_s"] <= LAG_S
        and got["metrics_readable"]
        and got["nonzero_exits"] == 0
        and got["autopilots_reporting"] == cfg.n_uav
        and got["autopilot_failsafes"] == 0
        and got["mode_changes_after_start"] == 0
        and not got["processes_left"]
    )
    return FaultRow(
        fault="supervisor killed over MAVLink (PX4)", command=redo_command("mavlink-links", quick),
        criterion=f"no autopilot failsafe or mode change, sim and agents exit 0; ticks.csv readable up to <= "
                  f"{LAG_S:g} s before the kill, metrics.json readable, no process left",
        measured=got, passed=bool(ok))  # fmt: skip


def plan_loss_row(quick: bool, work: Path) -> FaultRow:
    """40 % loss on every plan link for the whole run over PX4: the formation holds, no autopilot failsafe."""
    dur = 10.0 if quick else 20.0
    cfg = mavlink_config(f"duration_s={dur:g}", f"links.default.loss={LOSS}")
    out = work / "mavlink-plan-loss"
    with LiveRun(cfg, out, managed=True) as run:
        rc = run.join(60 + 2 * dur)
    m = json.loads((out / "metrics.json").read_text())
    ap = [v.get("autopilot", {}) for v in m["vehicle"]["per_uav"].values()]
    links = m["links"].values()
    measured = {"formation_rmse_m": m["formation_rmse_m"], "min_separation_m": m["min_separation_m"],
                "d_min_m": cfg.nmpc.d_min, "injected_loss_frac": sum(lk["dropped_injected"] for lk in links)
                / max(1, sum(lk["received"] for lk in links)),
                "autopilot_failsafes": sum(a.get("failsafes", 0) for a in ap), "exit": rc}  # fmt: skip
    ok = (
        m["formation_rmse_m"] <= 0.10
        and m["min_separation_m"] >= cfg.nmpc.d_min
        and measured["autopilot_failsafes"] == 0
        and rc == 0
    )
    return FaultRow(
        fault=f"plan loss {LOSS:.0%} on every link over MAVLink (PX4)", command=redo_command("mavlink-links", quick),
        criterion="formation RMSE <= 0.10 m, min separation >= d_min, no autopilot failsafe, exit 0",
        measured=measured, passed=bool(ok), note=f"verdict {m['verdict']}: {m['verdict_reason']}")  # fmt: skip


def mavlink_links_rows(quick: bool, work: Path) -> list[FaultRow]:
    return [supervisor_killed_row(quick, work), plan_loss_row(quick, work)]
