"""The router-outage row of ``swarmrt eval faults``: the lab topology on loopback, its router down for 3 s.

Protocol: ``python -m swarmrt.run.router`` on a free loopback port; the supervisor and the sim as clients with
``deploy/zenoh/ground-client.json5``, three agents as clients with ``deploy/zenoh/drone.json5`` (both with the
router's address replaced by the loopback one), ``deploy/configs/lab_wifi.yaml`` (realtime), 16 s of sim time.
At sim time ~4 s (ticks.csv rows) the router is SIGKILLed, and started again on the same port 3 s later.
Measured: per UAV the sim's failsafe entries and worst drift (the hold point is where the UAV was when its
agent's liveliness vanished), whether ticks were recorded after the outage, the gaps ``metrics.json`` marks
(``tick_gaps``), and the exit codes. Pass: every UAV entered the failsafe and drifted <= 0.5 m, the run
recorded ticks after the outage, and the gap is marked.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from swarmrt.evaluation.faults.procs import ticks_rows, wait_for
from swarmrt.evaluation.faults.rows import FaultRow
from swarmrt.run.launch import free_ports

ROOT = Path(__file__).resolve().parents[3]
OUTAGE_S = 3.0
CRITERION = (
    "every UAV held by the failsafe within 0.5 m; ticks recorded after the outage; metrics.json marks the gap "
    "(tick_gaps)"
)


def _router(endpoint: str, log: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "swarmrt.run.router", "--listen", endpoint, "--swarm", "lab"]
    with open(log, "ab") as fh:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    wait_for(lambda: "router up" in log.read_text(errors="replace"), 30, "the router")
    return proc


def outage_run(work: Path, sets: list[str] = ()) -> tuple[dict, list[int], int]:
    """Fly the lab topology (module docstring) in ``work`` with the extra config overrides ``sets``, the router
    down for ``OUTAGE_S`` at ~4 s of ticks; returns (metrics.json, the exit codes, ticks.csv rows before it)."""
    work.mkdir(parents=True, exist_ok=True)
    endpoint = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    zdir = ROOT / "deploy" / "zenoh"
    drone, ground = work / "drone.json5", work / "ground.json5"
    drone.write_text((zdir / "drone.json5").read_text().replace("tcp/192.168.1.10:7447", endpoint))
    ground.write_text((zdir / "ground-client.json5").read_text().replace("tcp/127.0.0.1:7447", endpoint))
    out = work / "run"
    common = ["--config", str(ROOT / "deploy" / "configs" / "lab_wifi.yaml"), "--set", "duration_s=16",
              "--set", "sim.startup_timeout_s=60"]  # fmt: skip
    for s in sets:
        common += ["--set", s]
    runs = [["swarmrt.run.supervisor", "--zenoh-config", str(ground), "--out", str(out)]]
    runs += [["agents", "--id", str(i), "--zenoh-config", str(drone)] for i in range(3)]
    runs += [["sim", "--zenoh-config", str(ground)]]
    procs: list[subprocess.Popen] = []
    routers = [_router(endpoint, work / "router.log")]
    try:
        for i, (module, *extra) in enumerate(runs):
            with open(work / f"p{i}.log", "wb") as fh:
                procs.append(subprocess.Popen([sys.executable, "-m", module, *common, *extra], cwd=ROOT, stdout=fh,
                                              stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL))  # fmt: skip
        wait_for(lambda: ticks_rows(out) >= 80, 120, "4 s of ticks")  # lab: 20 Hz
        rows_before = ticks_rows(out)
        routers[0].kill()
        routers[0].wait(10)
        time.sleep(OUTAGE_S)
        routers.append(_router(endpoint, work / "router.log"))
        rcs = [p.wait(timeout=120) for p in procs]
    finally:
        for p in [*procs, *routers]:
            if p.poll() is None:
                p.kill()
                p.wait(10)
    return json.loads((out / "metrics.json").read_text()), rcs, rows_before


def held_through(m: dict, rcs: list[int], rows_before: int) -> tuple[dict, bool]:
    """The row's numbers from an :func:`outage_run` and whether its criterion (module docstring) held."""
    per = (m.get("sim") or {}).get("per_uav") or {}
    fs = [per.get(str(i), {}).get("failsafe", {}) for i in range(3)]
    entries = [f.get("entries", 0) for f in fs]
    drift = max((f.get("worst_drift_m", 0.0) for f in fs), default=None) if per else None
    gaps = m.get("tick_gaps") or []
    longest = max((b - a for a, b in gaps), default=0.0)
    after = m.get("ticks_recorded", 0) > rows_before + 20
    measured = {"uavs_in_failsafe": sum(e > 0 for e in entries), "worst_drift_m": drift,
                "gaps_marked": len(gaps), "longest_gap_s": longest, "ticks_recorded": m.get("ticks_recorded"),
                "ticks_expected": m.get("ticks_expected"), "nonzero_exits": sum(rc != 0 for rc in rcs),
                "min_separation_m": m.get("min_separation_m")}  # fmt: skip
    ok = all(e > 0 for e in entries) and drift is not None and drift <= 0.5 and after and bool(gaps)
    return measured, bool(ok)


def router_outage_row(quick: bool, work: Path) -> FaultRow:  # noqa: ARG001 (the same run either way)
    """Every UAV held within 0.5 m through a 3 s router outage; the run resumes and marks the gap."""
    measured, ok = held_through(*outage_run(work / "router-outage"))
    return FaultRow(
        fault="router outage of 3 s (lab topology on loopback)",
        command="swarmrt eval faults --only router-outage",
        criterion=CRITERION,
        measured=measured, passed=ok)  # fmt: skip
