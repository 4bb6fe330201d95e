"""What the process-level fault rows share: a run of the real processes, a bus tap, process bookkeeping.

A :class:`LiveRun` is ``swarmrt run`` in a context manager: the :class:`~swarmrt.run.launch.Launcher` spawns the
sim, the agents and the supervisor over zenoh on loopback (explicit endpoints, multicast scouting off, free
ports), optionally with its wait loop (restarts, failure handling) on a thread, and stops every child on exit,
whatever happened. :class:`Tap` is one more peer on the run's bus that follows the sim clock, agent statuses
and commands, stamping each with ``time.monotonic``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from bus_schemas import AgentStatus, Command, DroneState, keys
from swarmrt.bus import Bus, loopback_config
from swarmrt.config import RunConfig, load_config
from swarmrt.evaluation.faults.rows import CIRCLE
from swarmrt.run.launch import Launcher, free_ports
from swarmrt.run.runlog import read_ticks_csv

ROOT = Path(__file__).resolve().parents[3]
BASE = [
    *CIRCLE,
    "supervisor.print_every_s=0.5",
    # generous wall-clock limits: a loaded 2-core box must not turn a slow tick into a held command
    "sim.lockstep_timeout_s=10",
    "agent.plan_wait_s=10",
]


def wait_for(pred: Callable[[], bool], timeout: float, what: str, every: float = 0.05) -> None:
    """Poll ``pred`` until true; TimeoutError naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(every)


def run_pids(marker: str) -> dict[int, list[str]]:
    """pid -> argv of every live (non-zombie) process but this one whose command line contains ``marker``."""
    found, me = {}, os.getpid()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == me:
            continue
        try:
            argv = (d / "cmdline").read_bytes().decode(errors="replace").split("\0")[:-1]
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z" and any(marker in a for a in argv):
            found[int(d.name)] = argv
    return found


def kill_all(marker: str) -> None:
    """SIGKILL every process :func:`run_pids` finds for ``marker`` (clean-up after a launcher was killed)."""
    for pid in run_pids(marker):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def reap(procs, grace_s: float = 10.0) -> None:
    """Stop every ``subprocess.Popen`` in ``procs`` (an iterable): SIGTERM to those still running, then wait
    up to ``grace_s`` each and SIGKILL what is left (tests and fault rows: no orphans, even on failure)."""
    procs = list(procs)
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def listen_ports(marker: str) -> list[int]:
    """Loopback ports the processes whose command line contains ``marker`` listen on (``--listen``)."""
    ports = []
    for argv in run_pids(marker).values():
        for a, b in zip(argv, argv[1:], strict=False):
            if a == "--listen" and b.startswith("tcp/127.0.0.1:"):
                ports.append(int(b.rsplit(":", 1)[1]))
    return ports


def readable(out: Path, t_kill: float) -> dict[str, float | int | None]:
    """How much of a killed run's folder can be read: last ticks.csv time and the lag behind the kill."""
    try:
        ticks = read_ticks_csv(out / "ticks.csv", partial=True)
        last = float(ticks.t[-1]) if len(ticks.t) else None
    except (OSError, ValueError):
        last = None
    try:
        status = json.loads((out / "metrics.json").read_text()).get("status")
    except (OSError, ValueError):
        status = None
    return {"t_kill_s": t_kill, "last_tick_s": last, "lag_s": None if last is None else t_kill - last,
            "metrics_readable": int(status is not None)}  # fmt: skip


def swarmrt_run(out: Path, config: str, *sets: str) -> subprocess.Popen:
    """``swarmrt run CONFIG --out OUT --set ...`` as its own process (output discarded), in the repository root."""
    cmd = [sys.executable, "-m", "swarmrt.cli", "run", config, "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def kill_and_look(proc: subprocess.Popen, out: Path, within_s: float = 10.0) -> dict[int, list[str]]:
    """SIGKILL the launcher ``proc``; the processes of run ``out`` still alive ``within_s`` later (returns
    early, empty, once none has been seen for 1 s on end: a child between fork and exec carries the
    launcher's command line, so it is seen too)."""
    proc.kill()
    proc.wait(10)
    end, clear_since = time.monotonic() + within_s, None
    while time.monotonic() < end:
        if run_pids(str(out)):
            clear_since = None
        elif clear_since is None:
            clear_since = time.monotonic()
        elif time.monotonic() - clear_since >= 1.0:
            return {}
        time.sleep(0.1)
    return run_pids(str(out))


def ticks_rows(out: Path) -> int:
    """Data rows flushed to ``out/ticks.csv`` so far (0 if none)."""
    try:
        return max(len((out / "ticks.csv").read_bytes().splitlines()) - 1, 0)
    except OSError:
        return 0


class LiveRun:
    """The real processes of one run (``with LiveRun(cfg, out, managed=True) as run:``).

    ``managed``: the launcher's wait loop runs on a thread (``rc`` once it returns), so it restarts crashed
    agents and ends the run as ``swarmrt run`` does; unmanaged, the test kills and waits by itself."""

    def __init__(self, cfg: RunConfig, out: Path, managed: bool = False) -> None:
        self.cfg, self.out = cfg, Path(out)
        self.launcher = Launcher(cfg, self.out, quiet=True)
        self.managed, self.rc = managed, None
        self._thread: threading.Thread | None = None

    def __enter__(self) -> LiveRun:
        self.launcher.start()
        if self.managed:
            self._thread = threading.Thread(target=self._wait, daemon=True)
            self._thread.start()
        return self

    def _wait(self) -> None:
        self.rc = self.launcher.wait()

    def child(self, name: str):
        return next(c for c in self.launcher.children if c.name == name)

    def join(self, timeout: float) -> int | None:
        """Managed: wait for the launcher's verdict. Unmanaged: wait for every child still running."""
        if self._thread is not None:
            self._thread.join(timeout)
            return self.rc
        deadline = time.monotonic() + timeout
        for c in self.launcher.children:
            c.proc.wait(timeout=max(deadline - time.monotonic(), 0.1))
        return 0

    def __exit__(self, *exc: object) -> None:
        self.launcher.stop(grace_s=3.0)
        if self._thread is not None:
            self._thread.join(10)


def kill_agent(run: LiveRun, tap, name: str, at_s: float, restart: bool) -> tuple[float, float | None]:
    """SIGKILL agent ``name`` of ``run`` at sim time ``at_s`` (a bus ``tap``); with ``restart`` wait for the
    launcher to start it again. Returns the sim times [s] of the kill and of the restart (None without)."""
    tap.wait_sim_time(at_s, 120)
    agent = run.child(name)
    t_kill = tap.poll()
    agent.proc.kill()
    if not restart:
        return t_kill, None
    wait_for(lambda: (tap.poll(), agent.restarts)[1] >= 1, 30, "the restart")
    return t_kill, tap.poll()


class Tap:
    """A bus peer on a running launcher: newest sim time, agents' vehicle-lost statuses, commands seen."""

    def __init__(self, launcher: Launcher | list[int], cfg: RunConfig) -> None:
        ports = launcher if isinstance(launcher, list) else [launcher.ports[n] for n in ("sim", "supervisor")]
        self.bus = Bus(loopback_config(free_ports(1)[0], ports)).open()
        sw = cfg.swarm
        self.states = self.bus.subscribe(keys.all_states(sw), DroneState, capacity=4096)
        self.status = self.bus.subscribe(keys.all_statuses(sw), AgentStatus, capacity=4096)
        self.cmds = self.bus.subscribe(keys.all_cmds(sw), Command, capacity=8192)
        self.t = -1.0
        self.lost_at: dict[int, float] = {}  # uav -> wall time its first vehicle_lost status arrived
        self.cmd_times: list[tuple[int, float]] = []  # (uav, wall time) of every command seen

    def poll(self) -> float:
        """Drain everything; returns the newest sim time seen [s]."""
        for _, s, _ in self.states.drain():
            self.t = max(self.t, s.t)
        for _, st, t in self.status.drain():
            if st.vehicle_lost:
                self.lost_at.setdefault(st.uav, t)
        self.cmd_times += [(c.uav, t) for _, c, t in self.cmds.drain()]
        return self.t

    def wait_sim_time(self, t: float, timeout: float) -> None:
        wait_for(lambda: self.poll() >= t, timeout, f"sim time {t:g} s")

    def close(self) -> None:
        self.bus.close()


def config(*overrides: str) -> RunConfig:
    """The fault rows' 3-UAV triangle on a circle (:data:`BASE`) with ``overrides``."""
    return load_config(None, [*BASE, *overrides])
