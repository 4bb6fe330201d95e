"""Crash-safe recording with the real processes: a supervisor killed with SIGKILL leaves a run folder that
is readable up to <= 2 s before the kill, ``swarmrt report`` rebuilds it, and a supervisor restarted on the
same folder resumes it. Also: a forged ``RunControl(done)`` does not end the run, and a run whose
separation goes below d_min exits 3.

"2 s before the kill" is measured on the sim's clock (the same as the wall clock in realtime; lockstep runs
faster than the wall, and the supervisor flushes by whichever comes first): a tap on the bus holds the
newest state's time at the moment of the kill.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bus_schemas import DroneState, Header, RunControl, keys
from swarmrt.bus import Bus, loopback_config
from swarmrt.run.launch import free_ports
from swarmrt.run.runlog import read_ticks_csv

from .conftest import pid_exists
from .test_faults import _ticks_logged, wait_for

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[2]
LOST_S = 2.0  # the target: readable up to <= 2 s before the kill


class Tap:
    """A bus peer connected to the run that follows the newest DroneState (sim time [s])."""

    def __init__(self, launcher, cfg) -> None:
        ports = [launcher.ports[n] for n in ("sim", "supervisor")]
        self.bus = Bus(loopback_config(free_ports(1)[0], ports)).open()
        self.sub = self.bus.subscribe(keys.all_states(cfg.swarm), DroneState, capacity=4096)
        self.t = -1.0

    def newest(self) -> float:
        for _, s, _ in self.sub.drain():
            self.t = max(self.t, s.t)
        return self.t

    def wait_sim_time(self, t: float, timeout: float) -> None:
        wait_for(lambda: self.newest() >= t, timeout, f"sim time {t} s")

    def close(self) -> None:
        self.bus.close()


def _kill_supervisor(launcher, tap: Tap) -> tuple[float, list[str]]:
    """SIGKILL the supervisor; returns the newest sim time at the kill and its command line."""
    sup = next(c for c in launcher.children if c.role == "supervisor")
    argv = Path(f"/proc/{sup.proc.pid}/cmdline").read_bytes().decode().split("\0")[:-1]
    t_kill = tap.newest()
    sup.proc.send_signal(signal.SIGKILL)
    sup.proc.wait(timeout=10)
    return max(t_kill, tap.newest()), argv


@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_killed_supervisor_leaves_a_readable_folder_and_report_rebuilds_it(launch, clock):
    launcher, cfg, out = launch(f"clock={clock}", "duration_s=60")
    wait_for(lambda: _ticks_logged(out), 60, "the run to start")
    tap = Tap(launcher, cfg)
    try:
        tap.wait_sim_time(6.0, 30)
        t_kill, _ = _kill_supervisor(launcher, tap)
    finally:
        tap.close()
    assert launcher.wait() == 1  # the supervisor died: the launcher stops the rest
    ticks = read_ticks_csv(out / "ticks.csv", partial=True)
    m = json.loads((out / "metrics.json").read_text())
    csv_lag = t_kill - float(ticks.t[-1])
    json_lag = t_kill - m["ticks_recorded"] * cfg.nmpc.dt
    print(
        f"\n{clock}: kill at sim t={t_kill:.2f} s: ticks.csv up to {csv_lag:.2f} s before, metrics.json {json_lag:.2f} s"
    )
    assert csv_lag <= LOST_S  # every row up to the last flush (1 s)
    assert json_lag <= cfg.supervisor.checkpoint_every_s + 0.5  # the last checkpoint (2 s) and its lateness
    assert m["status"] == "running" and m["verdict"] == "incomplete"
    assert np.isfinite(ticks.pos).all() and np.allclose(np.diff(ticks.t), cfg.nmpc.dt)

    r = subprocess.run(
        [sys.executable, "-m", "swarmrt.cli", "report", str(out)], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr
    assert "status aborted" in r.stdout and "missing:" in r.stdout and "verdict incomplete" in r.stdout
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "aborted" and m["ticks_recorded"] == ticks.t.size
    assert m["formation_rmse_m"] <= 0.10 and m["min_separation_m"] >= cfg.nmpc.d_min
    for name in ("trajectories_3d.png", "distances.png", "tracking.png"):
        assert (out / name).stat().st_size > 0


def test_restarted_supervisor_resumes_the_same_folder(launch):
    launcher, cfg, out = launch("clock=realtime", "duration_s=12")
    wait_for(lambda: _ticks_logged(out), 60, "the run to start")
    tap = Tap(launcher, cfg)
    new = None
    try:
        tap.wait_sim_time(4.0, 30)
        _, argv = _kill_supervisor(launcher, tap)
        before = read_ticks_csv(out / "ticks.csv", partial=True).t.size
        # the same command line on a fresh port, connected to every other process (they connected to it)
        at = argv.index("--listen")
        argv[at + 1] = f"tcp/127.0.0.1:{free_ports(1)[0]}"
        others = [p for n, p in launcher.ports.items() if n != "supervisor"]
        with open(out / "logs" / "supervisor2.log", "wb") as fh:
            new = subprocess.Popen(
                [*argv, *[a for p in others for a in ("--connect", f"tcp/127.0.0.1:{p}")]],
                stdout=fh,
                stderr=subprocess.STDOUT,
            )
        for c in launcher.children:
            if c.role != "supervisor":
                assert c.proc.wait(timeout=120) == 0, c.name
        rc = new.wait(timeout=60)
    finally:
        tap.close()
        if new is not None and new.poll() is None:
            new.kill()
            new.wait()
    log = (out / "logs" / "supervisor2.log").read_text()
    assert "resuming into" in log and f"{before} ticks already recorded" in log
    ticks = read_ticks_csv(out / "ticks.csv")  # strict: every row whole
    m = json.loads((out / "metrics.json").read_text())
    assert ticks.t.size == cfg.steps  # rows for every tick, the ones nobody saw as NaN
    np.testing.assert_allclose(ticks.t, cfg.nmpc.dt * np.arange(cfg.steps), atol=1e-9)
    seen = np.isfinite(ticks.pos).all(axis=(1, 2))
    assert seen[:before].all() and seen[-20:].all() and m["ticks_recorded"] == int(seen.sum())
    assert (
        m["supervisor_restarts"] == 1 and m["status"] == "complete" and set(m["per_uav"]) == {"0", "1", "2"}
    )
    gap = cfg.steps - int(seen.sum())
    print(
        f"\nresumed after {before} ticks; {gap} ticks ({gap * cfg.nmpc.dt:.2f} s) passed with no supervisor"
    )
    assert (
        gap > 0
        and m["verdict"] == "incomplete"
        and f"{gap} of {cfg.steps} ticks missing" in m["verdict_reason"]
    )
    assert rc == 4  # incomplete: the ticks it was down for are missing
    assert m["min_separation_m"] >= cfg.nmpc.d_min


def test_forged_run_control_does_not_end_the_run(launch):
    launcher, cfg, out = launch("duration_s=20")
    wait_for(lambda: _ticks_logged(out), 60, "the run to start")
    sent = 0
    with Bus(loopback_config(free_ports(1)[0], [launcher.ports["supervisor"], launcher.ports["sim"]])) as bus:
        pub = bus.publisher(keys.control(cfg.swarm), block=True)
        pub.wait_matching(5.0)
        while any(c.proc.poll() is None for c in launcher.children if c.role == "agent") and sent < 400:
            src, pid = ("sim", 1) if sent % 2 else ("evil", os.getpid())  # the sim's name, or not its pid
            pub.put(
                RunControl(header=Header(src=src, seq=sent, stamp=0.0), event="done", k=1, t=0.0, pid=pid)
            )
            sent += 1
            time.sleep(0.01)
        assert launcher.wait() == 0
    m = json.loads((out / "metrics.json").read_text())
    assert sent >= 20 and m["control_rejected"] >= 10 and m["status"] == "complete"
    assert m["ticks_recorded"] == cfg.steps
    assert all(u["ticks"] == cfg.steps for u in m["per_uav"].values())  # no agent stopped early
    assert m["verdict"] == "ok"
    for i in range(cfg.n_uav):
        assert "ignoring RunControl(done)" in (out / "logs" / f"agent{i}.log").read_text()


def _close_start_seed() -> int:
    """A seed whose jittered start puts two UAVs closer than d_min = 0.5 m."""
    from sim.core import Simulator
    from swarmrt.config import load_config

    for seed in range(500):
        x = Simulator(load_config(None, ["sim.x0_jitter=0.8", f"seed={seed}"]))._x0()[:, :3]
        if min(np.linalg.norm(x[i] - x[j]) for i in range(3) for j in range(i + 1, 3)) < 0.3:
            return seed
    pytest.skip("no seed puts two UAVs within 0.3 m at the start")


def test_separation_below_d_min_exits_3_with_the_reason(tmp_path):
    seed = _close_start_seed()
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "swarmrt.cli", "run", "deploy/configs/local_sim.yaml", "--out", str(out),
           "--set", "duration_s=3", "--set", "sim.x0_jitter=0.8", "--set", f"seed={seed}"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert r.returncode == 3, r.stdout + r.stderr
    assert "verdict safety_violation: min separation" in r.stderr and "below d_min 0.5 m" in r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["verdict"] == "safety_violation" and m["min_separation_m"] < 0.5
    assert not [p for p in m["processes"] if pid_exists(p["pid"])]


def test_supervisor_counts_agents_by_liveliness_and_says_when_one_goes(launch):
    launcher, cfg, out = launch("clock=realtime", "duration_s=8")
    wait_for(lambda: _ticks_logged(out), 60, "the run to start")
    time.sleep(1.5)
    next(c for c in launcher.children if c.name == "agent2").proc.kill()
    for c in launcher.children:
        if c.name != "agent2":
            c.proc.wait(timeout=120)
    log = (out / "logs" / "supervisor.log").read_text()
    assert "uav2 is gone (its liveliness token vanished); agents alive 2/3" in log
    lines = [ln for ln in log.splitlines() if ln.startswith("[supervisor] t=")]
    assert "agents alive 3/3" in lines[0] and any("agents alive 2/3" in ln for ln in lines[1:])
    m = json.loads((out / "metrics.json").read_text())
    assert {"who": "uav2", "event": "gone"}.items() <= next(
        e for e in m["liveliness_events"] if e["who"] == "uav2" and e["event"] == "gone"
    ).items()
    assert m["verdict"] == "incomplete" and "no final report from UAV(s) 2" in m["verdict_reason"]
