"""Process faults: a crashed child, Ctrl-C/SIGTERM, a dead neighbour, garbage on the bus, a bad config."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from bus_schemas import keys
from swarmrt.bus import Bus, loopback_config
from swarmrt.run.launch import free_ports
from swarmrt.run.runlog import read_ticks_csv

from .conftest import children_alive, pid_exists

pytestmark = pytest.mark.integration


def wait_for(pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def _ticks_logged(out) -> bool:
    log = out / "logs" / "supervisor.log"
    return log.exists() and "[supervisor] t=" in log.read_text()


def test_crashed_child_fails_the_run_with_its_name_and_log_tail(launch, caplog):
    launcher, _, out = launch("duration_s=30")
    wait_for(lambda: _ticks_logged(out), 60, "the run to start")
    victim = next(c for c in launcher.children if c.name == "agent1")
    victim.proc.send_signal(signal.SIGKILL)
    with caplog.at_level("ERROR", logger="swarmrt.run.launch"):
        assert launcher.wait() == 1
    err = "\n".join(r.getMessage() for r in caplog.records if r.levelname == "ERROR")
    assert "agent1" in err and f"pid {victim.proc.pid}" in err and "last lines of" in err
    assert not children_alive(launcher)


def test_sigterm_to_swarmrt_run_leaves_no_orphans(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmrt.cli", "demo", "--out", str(out), "--set", "duration_s=60"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        wait_for(lambda: _ticks_logged(out), 60, "the run to start")
        kids = [
            int(p)
            for p in subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout.split()
            if int(p) != proc.pid
        ]
        assert len(kids) >= 5
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 130
        wait_for(lambda: not any(pid_exists(p) for p in kids), 10, "children to exit")
    finally:
        if proc.poll() is None:
            proc.kill()
        subprocess.run(["pkill", "-9", "-f", str(out)])


def _kill_agent2_and_finish(launcher, out, after_s: float):
    wait_for(lambda: _ticks_logged(out), 60, "the run to start")
    time.sleep(after_s)
    dead = next(c for c in launcher.children if c.name == "agent2")
    dead.proc.kill()
    rest = [c for c in launcher.children if c.name != "agent2"]
    for c in rest:
        c.proc.wait(timeout=120)
    return {c.name: c.proc.returncode for c in rest}


def _killed_uav_stays_put(out, cfg, m: dict, uav: int = 2) -> float:
    """The killed agent's UAV: held by the failsafe from the first tick it missed, within 0.5 m of where it
    was at its last command (the position the agent last answered) until the end. Returns that drift [m]."""
    sim_log = (out / "logs" / "sim.log").read_text()
    hit = re.search(rf"uav{uav}: agent gone \(liveliness\), last command for tick (\d+): position-hold "
                    rf"failsafe engaged at tick (\d+)", sim_log)  # fmt: skip
    assert hit, sim_log[-3000:]
    last, entry = int(hit[1]), int(hit[2])
    assert entry == last + 1  # at once, not after failsafe_after_s of its last force
    ticks = read_ticks_csv(out / "ticks.csv")
    k = np.rint(ticks.t / cfg.nmpc.dt).astype(int)
    p = ticks.pos[k >= last, uav]
    assert k[k >= last][0] == last and len(p) > 2.0 / cfg.nmpc.dt  # recorded, for more than 2 s after
    drift = float(np.linalg.norm(p - p[0], axis=1).max())
    assert drift < 0.5
    fs = m["sim"]["per_uav"][str(uav)]["failsafe"]
    assert fs["entries"] == 1 and fs["releases"] == 0 and fs["worst_drift_m"] < 0.5
    assert fs["time_s"] == pytest.approx((ticks.t[-1] - last * cfg.nmpc.dt), abs=0.2)
    # the held UAV's own commands were never clamped (a neighbour dodging it may hit the tilt limit: counted)
    assert m["sim"]["per_uav"][str(uav)]["commands"]["clamped"] == 0 and m["sim"]["rejected"] == 0
    return drift


def test_dead_neighbour_others_keep_flying_safely(launch):
    launcher, cfg, out = launch("duration_s=20")  # the kill must land well before the end
    rc = _kill_agent2_and_finish(launcher, out, 1.0)
    assert rc["sim"] == 0 and rc["agent0"] == 0 and rc["agent1"] == 0
    assert rc["supervisor"] == 4  # it wrote the run folder but reports the missing final report
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["per_uav"]) == {"0", "1"}
    for uav in ("0", "1"):
        assert m["per_uav"][uav]["stale_neighbour_ticks"] > 0  # UAV 2 went silent: stale fallback used
        assert m["per_uav"][uav]["solver_failures"] == 0
        assert m["per_uav"][uav]["failsafe"]["entries"] == 0
    _killed_uav_stays_put(out, cfg, m)
    # UAV 2 now stops and holds; a neighbour that predicts it on its late plan can pass too close (measured
    # 0.05-0.41 m in 3 of 6 runs, depending on where the kill lands): issue 11 part 4 (neighbour safety)
    assert m["min_separation_m"] >= cfg.nmpc.d_min


def test_dead_neighbour_in_realtime_its_uav_is_held_in_place(launch):
    """Realtime used to apply a killed agent's last force until the end (20-45 m off, accelerating). Now the
    sim ages commands by their tick and sees the agent's token go: measured drift 0.21 m, ~22 s per run.
    (The neighbours' separation from a UAV that stops is the neighbour-safety work's, not checked here.)"""
    launcher, cfg, out = launch("clock=realtime", "duration_s=8")
    rc = _kill_agent2_and_finish(launcher, out, 2.0)
    assert rc["sim"] == 0 and rc["supervisor"] == 4
    m = json.loads((out / "metrics.json").read_text())
    _killed_uav_stays_put(out, cfg, m)


def test_garbage_on_the_bus_is_counted_and_dropped(launch):
    port = free_ports(1)[0]
    launcher, cfg, out = launch("duration_s=20")
    wait_for(lambda: _ticks_logged(out), 60, "the run to start")
    sent = 0
    with Bus(loopback_config(port, [launcher.ports["supervisor"]])) as bus:
        while children_alive(launcher) and sent < 200:  # garbage on UAV 1's plan and UAV 0's state keys
            bus.put_raw(keys.plan(cfg.swarm, 1), b"\x93garbage")
            bus.put_raw(keys.state(cfg.swarm, 0), b"\xc1")
            sent += 1
            time.sleep(0.01)
        assert launcher.wait() == 0
    assert sent >= 20
    m = json.loads((out / "metrics.json").read_text())
    # agents 0 and 2 subscribe to UAV 1's plans, agent 0 and the supervisor to UAV 0's state; UAV 1 to neither.
    # (Counts are lower than `sent`: puts made while the new session is still being discovered are lost.)
    assert m["per_uav"]["0"]["decode_errors"] >= 10 and m["per_uav"]["2"]["decode_errors"] >= 5
    assert m["per_uav"]["1"]["decode_errors"] == 0
    assert m["decode_errors"] > m["per_uav"]["0"]["decode_errors"] + m["per_uav"]["2"]["decode_errors"]
    assert m["formation_rmse_m"] <= 0.10


def test_bad_config_names_the_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("nmpc:\n  horizon: 100\nlinks:\n  default: {loss: 0.1, dealy_ms: 5}\n")
    r = subprocess.run([sys.executable, "-m", "swarmrt.cli", "run", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2
    assert "nmpc.horizon" in r.stderr and "links.default.dealy_ms" in r.stderr
