"""``swarmrt run`` / ``swarmrt demo``: start the sim, M agents and the supervisor as separate OS processes.

Each child is ``python -m sim|agents|swarmrt.run.supervisor`` (fork+exec, never a bare fork after zenoh is
loaded), with its own zenoh peer session on loopback: multicast scouting off, each listening on its own
port and connecting to every process started before it. Each child's stdout and stderr (its log lines,
see :mod:`swarmrt.logs`; ``--log-level`` is passed on) go to ``OUT/logs/<name>.log``. A child that exits
non-zero fails the run: the launcher logs its name and the tail of its log and stops the rest.
Ctrl-C / SIGTERM stops every child (SIGTERM, then SIGKILL after 5 s); children also get SIGTERM if the
launcher dies (PR_SET_PDEATHSIG), so no process is left behind.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from swarmrt import logs
from swarmrt.config import ConfigError, ResidualChoice, RunConfig, dump_config, load_config
from swarmrt.fileio import atomic_write_text
from swarmrt.residual import NO_CHECKPOINT

log = logging.getLogger(__name__)


@dataclass
class Child:
    name: str
    role: str
    proc: subprocess.Popen
    log: Path


def free_ports(n: int) -> list[int]:
    socks, ports = [], []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.bind(("127.0.0.1", 0))
        socks.append(s)
        ports.append(s.getsockname()[1])
    for s in socks:
        s.close()
    return ports


def tail(path: Path, n: int = 25) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "<no log>"


class Launcher:
    """``log_level`` is passed to every child as ``--log-level`` (default: the level of this process's
    :func:`swarmrt.logs.setup`, INFO if none)."""

    def __init__(self, cfg: RunConfig, out: Path, quiet: bool = False, log_level: str | None = None) -> None:
        self.cfg, self.out, self.quiet = cfg, Path(out), quiet
        self.log_level = log_level or logs.current_level()
        self.children: list[Child] = []
        self.ports: dict[str, int] = {}  # child name -> its loopback listen port

    def _spawn(
        self,
        name: str,
        role: str,
        module: str,
        extra: list[str],
        port: int,
        earlier: list[int],
        cfg_path: Path,
    ) -> None:
        cmd = [sys.executable, "-m", module, "--config", str(cfg_path), "--listen", f"tcp/127.0.0.1:{port}"]
        for p in earlier:
            cmd += ["--connect", f"tcp/127.0.0.1:{p}"]
        cmd += [*extra, "--log-level", self.log_level]
        self.ports[name] = port
        log_path = self.out / "logs" / f"{name}.log"
        fh = open(log_path, "wb")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
        fh.close()
        self.children.append(Child(name, role, proc, log_path))
        log.debug("started %s (pid %d): %s", name, proc.pid, " ".join(cmd))

    def start(self) -> None:
        cfg = self.cfg
        (self.out / "logs").mkdir(parents=True, exist_ok=True)
        cfg_path = self.out / "config.yaml"
        atomic_write_text(cfg_path, dump_config(cfg))
        M = cfg.n_uav
        ports = (
            list(range(cfg.bus.base_port, cfg.bus.base_port + M + 2))
            if cfg.bus.base_port
            else free_ports(M + 2)
        )
        self._spawn(
            "supervisor",
            "supervisor",
            "swarmrt.run.supervisor",
            ["--out", str(self.out)],
            ports[0],
            [],
            cfg_path,
        )
        for i in range(M):
            self._spawn(
                f"agent{i}",
                "agent",
                "agents",
                ["--id", str(i)],
                ports[2 + i],
                ports[:1] + ports[2 : 2 + i],
                cfg_path,
            )
        self._spawn("sim", "sim", "sim", [], ports[1], ports[:1] + ports[2:], cfg_path)

    def _echo_status(self) -> None:
        """Relays the supervisor's live status lines (from its log) to this console."""
        sup = next((c for c in self.children if c.role == "supervisor"), None)
        if sup is None or self.quiet:
            return
        try:
            with open(sup.log, "rb") as fh:
                fh.seek(self._log_pos)
                chunk = fh.read()
        except OSError:
            return
        end = chunk.rfind(b"\n") + 1
        self._log_pos += end
        lines = [
            ln for ln in chunk[:end].decode(errors="replace").splitlines() if ln.startswith("[supervisor] t=")
        ]
        if lines:
            print(lines[-1], flush=True)

    def wait(self) -> int:
        """0 when every child exits 0; otherwise the first failure is reported and the rest stopped."""
        self._log_pos = 0
        last_echo = time.monotonic()
        while True:
            if time.monotonic() - last_echo >= 1.0:
                self._echo_status()
                last_echo = time.monotonic()
            running = 0
            for c in self.children:
                rc = c.proc.poll()
                if rc is None:
                    running += 1
                elif rc != 0:
                    log.error(
                        "%s (pid %d) exited with code %d, stopping the others; last lines of %s:\n%s",
                        c.name,
                        c.proc.pid,
                        rc,
                        c.log,
                        tail(c.log),
                    )
                    self.stop()
                    return 1
            if running == 0:
                log.debug("all %d processes exited 0", len(self.children))
                return 0
            time.sleep(0.05)

    def stop(self, grace_s: float = 5.0) -> None:
        running = [c for c in self.children if c.proc.poll() is None]
        if running:
            log.info("stopping %s (SIGTERM)", ", ".join(c.name for c in running))
        for c in running:
            c.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for c in self.children:
            try:
                c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning(
                    "%s (pid %d) still running %g s after SIGTERM: SIGKILL", c.name, c.proc.pid, grace_s
                )
                c.proc.kill()
                c.proc.wait()


def preflight_residuals(cfg: RunConfig) -> RunConfig:
    """Check every UAV's learned residual model can load (torch installed, checkpoint present) before any
    process starts. With ``agent.residual_fallback`` the UAVs whose model cannot load fly nominal DNMPC (one
    clear message); otherwise ``ConfigError`` naming the key."""
    import importlib.util

    has_torch = importlib.util.find_spec("torch") is not None
    missing: dict[int, str] = {}
    for uav in range(cfg.n_uav):
        choice = cfg.residual_for(uav)
        if choice.model in NO_CHECKPOINT:
            continue
        if not has_torch:
            missing[uav] = f"{choice.model}: torch is not installed (pip install -e '.[ml]')"
        elif not Path(choice.ckpt).is_file():
            missing[uav] = f"{choice.model}: checkpoint {choice.ckpt} not found"
    if not missing:
        return cfg
    first = next(iter(missing.values()))
    if not cfg.agent.residual_fallback:
        raise ConfigError(f"agent.residual_ckpt: {first} (set agent.residual_fallback=true to fly nominal)")
    log.warning(
        "residual model unavailable for UAV(s) %s (%s); falling back to nominal DNMPC (zero residual) for them",
        sorted(missing),
        first,
    )
    per = dict(cfg.agent.residual_per_uav)
    for uav in missing:
        per[uav] = ResidualChoice(model="zero")
    return cfg.model_copy(update={"agent": cfg.agent.model_copy(update={"residual_per_uav": per})})


def run(cfg: RunConfig, out: Path, log_level: str | None = None) -> int:
    try:
        cfg = preflight_residuals(cfg)
    except ConfigError as exc:
        print(f"swarmrt: config error: {exc}", file=sys.stderr)
        return 2
    launcher = Launcher(cfg, out, log_level=log_level)

    def _terminate(signum, frame):  # noqa: ARG001
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _terminate)
    try:
        launcher.start()
        print(
            f"swarmrt: {cfg.n_uav} agents + sim + supervisor running ({cfg.clock}, {cfg.duration_s:g} s of sim "
            f"time); logs in {out}/logs",
            flush=True,
        )
        rc = launcher.wait()
    except KeyboardInterrupt:
        log.warning("interrupted, stopping all processes")
        launcher.stop()
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
    if rc == 0:
        _summary(out)
    return rc


def _summary(out: Path) -> None:
    path = out / "metrics.json"
    if not path.is_file():
        log.warning("no metrics.json in %s", out)
        return
    m = json.loads(path.read_text())
    lk = m.get("links", {})
    sent = sum(v["received"] for v in lk.values()) or 0
    drop = sum(v["dropped_injected"] for v in lk.values())
    print(
        f"swarmrt: formation RMSE {m['formation_rmse_m']:.4f} m | tracking RMSE {m['tracking_rmse_m']:.4f} m | "
        f"min separation {m['min_separation_m']:.3f} m (d_min {m['d_min_m']} m) | injected loss "
        f"{drop}/{sent} plans | deadline misses {m['deadline_miss_rate']:.2%} | wall {m['wall_time_s']:.1f} s"
    )
    print(
        f"swarmrt: results in {out}/ (metrics.json, ticks.csv, trajectories_3d.png, distances.png, tracking.png)"
    )


def _default_out(name: str) -> Path:
    return Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{name}"


def _cmd_run(args: argparse.Namespace) -> int:
    try:
        cfg = load_config(args.config, args.set)
    except ConfigError as exc:
        print(f"swarmrt: config error: {exc}", file=sys.stderr)
        return 2
    return run(cfg, args.out or _default_out(Path(args.config).stem), getattr(args, "log_level", None))


def _cmd_demo(args: argparse.Namespace) -> int:
    try:
        cfg = load_config(None, args.set, preset="demo")
    except ConfigError as exc:
        print(f"swarmrt: config error: {exc}", file=sys.stderr)
        return 2
    return run(cfg, args.out or _default_out("demo"), getattr(args, "log_level", None))


def add_run_parser(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run a config: sim + one process per UAV + supervisor",
        description="Spawn the sim, M agents and the supervisor as separate OS processes over "
        "zenoh on loopback, wait for them, and write the run folder.",
    )
    p.add_argument("config", help="run config YAML (see deploy/configs/)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key, e.g. --set links.default.loss=0.2 (repeatable)",
    )
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<time>-<config>)")
    logs.add_argument(p, default=argparse.SUPPRESS)  # also passed on to every child
    p.set_defaults(func=_cmd_run)


def add_demo_parser(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="fly the default 3-UAV triangle (30 s, lockstep, 10%% loss, 50 ms delay)",
        description="3 UAVs in a triangle (d_ref 1.5 m) on a circle, 30 s of sim time in lockstep "
        "with 10%% loss and 50 ms delay on every UAV->UAV link; each UAV is its own "
        "process. Writes metrics.json, ticks.csv and plots.",
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<time>-demo)")
    logs.add_argument(p, default=argparse.SUPPRESS)  # also passed on to every child
    p.set_defaults(func=_cmd_demo)
