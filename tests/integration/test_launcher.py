"""The launcher killed with SIGKILL: at spawn (no orphan survives) and mid-run (no process left, the run
folder is written as aborted and readable up to <= 2 s before the kill).

Processes of a run are found by their command line, which names the run's unique ``--out`` folder; every
one still there at the end of a test is killed by pid in a ``finally``.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bus_schemas import DroneState, keys
from swarmrt.bus import Bus, loopback_config
from swarmrt.evaluation.faults.procs import kill_all as procs_kill_all
from swarmrt.evaluation.faults.procs import run_pids as procs_run_pids
from swarmrt.run.launch import free_ports
from swarmrt.run.runlog import read_ticks_csv

from .test_faults import _ticks_logged, wait_for

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[2]


def run_pids(out: Path) -> dict[int, list[str]]:
    """pid -> argv of every live (non-zombie) process whose command line names ``out``."""
    return procs_run_pids(str(out))


def start_run(out: Path, *sets: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "swarmrt.cli", "run", "deploy/configs/local_sim.yaml", "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def kill_all(out: Path) -> None:
    procs_kill_all(str(out))


@pytest.mark.parametrize(
    "when",
    [0.1, 0.3, 0.6, 1.0, "first child", "first child + 20 ms", "first child + 100 ms"],
)
def test_launcher_killed_at_spawn_leaves_no_orphan(tmp_path, when):
    """At fixed times, and in the window that used to leave orphans: right after a child was forked,
    before its imports (it arms the parent-death signal only after them without the bootstrap)."""
    out = tmp_path / "run"
    proc = start_run(out, "duration_s=60")
    try:
        if isinstance(when, float):
            time.sleep(when)
        else:
            wait_for(lambda: len(set(run_pids(out)) - {proc.pid}) >= 1, 30, "the first child")
            time.sleep({"first child + 20 ms": 0.02, "first child + 100 ms": 0.1}.get(when, 0.0))
        spawned = set(run_pids(out)) - {proc.pid}
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 8.0
        while run_pids(out) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = run_pids(out)
        print(f"\nkilled at {when} with {len(spawned)} children spawned; left after the wait: {len(left)}")
        assert not left, f"orphans after the launcher was killed at {when}: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
        kill_all(out)


def _sim_port(out: Path) -> int:
    for argv in run_pids(out).values():
        if "sim" in argv and "--listen" in argv:
            return int(argv[argv.index("--listen") + 1].rsplit(":", 1)[1])
    raise AssertionError("no sim process")


def test_launcher_killed_mid_run_leaves_no_process_and_an_aborted_readable_folder(tmp_path):
    out = tmp_path / "run"
    proc = start_run(out, "duration_s=30", "clock=realtime")
    try:
        wait_for(lambda: _ticks_logged(out), 60, "the run to start")
        with Bus(loopback_config(free_ports(1)[0], [_sim_port(out)])) as bus:
            sub = bus.subscribe(keys.all_states("local"), DroneState, capacity=4096)
            newest = [-1.0]

            def now() -> float:
                newest[0] = max([newest[0], *(s.t for _, s, _ in sub.drain())])
                return newest[0]

            wait_for(lambda: now() >= 5.0, 30, "sim time 5 s")
            kids = set(run_pids(out)) - {proc.pid}
            t_kill = now()
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
            t_kill = max(t_kill, now())
        wait_for(lambda: not run_pids(out), 10, "every child to exit")
        assert len(kids) == 5
    finally:
        if proc.poll() is None:
            proc.kill()
        kill_all(out)
    m = json.loads((out / "metrics.json").read_text())
    ticks = read_ticks_csv(out / "ticks.csv")
    lag = t_kill - float(ticks.t[-1])
    print(f"\nlauncher killed at sim t={t_kill:.2f} s: ticks.csv up to {lag:.2f} s before")
    assert m["status"] == "aborted" and m["verdict"] == "incomplete"  # the supervisor got SIGTERM
    assert lag <= 2.0 and m["ticks_recorded"] == ticks.t.size
    assert (out / "distances.png").stat().st_size > 0
