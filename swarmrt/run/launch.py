"""``swarmrt run`` / ``swarmrt demo``: start the sim, M agents and the supervisor as separate OS processes.

Each child is ``python -m swarmrt.run._boot <launcher pid> sim|agents|swarmrt.run.supervisor ...`` (fork+exec,
never a bare fork after zenoh is loaded): the bootstrap arms the parent-death signal and checks that the
launcher is still its parent before importing anything, so killing the launcher even while it spawns leaves
no orphan. Each child has its own zenoh peer session on loopback: multicast scouting off, each listening on
its own port and connecting to every process started before it. Each child's stdout and stderr (its log lines,
see :mod:`swarmrt.logs`; ``--log-level`` is passed on) go to ``OUT/logs/<name>.log``. A child that exits
non-zero fails the run: the launcher logs its name and the tail of its log and stops the rest, unless it is
an agent and ``launch.restart`` is ``on-failure``: then it is started again (same id, config and port; its old
log kept as ``agent<i>.log.<n>``) up to ``launch.max_restarts`` times, and rejoins the formation.
Ctrl-C / SIGTERM stops every child (SIGTERM, then SIGKILL after 5 s); children also get SIGTERM if the
launcher dies (PR_SET_PDEATHSIG), so no process is left behind.

Exit codes of ``swarmrt run`` / ``swarmrt demo`` (:data:`EXIT_HELP`): 0 verdict ``ok`` or ``degraded``,
1 a child process failed, 2 bad config, 3 verdict ``safety_violation``, 4 verdict ``incomplete``,
130 interrupted. The verdict and its one-line reason are printed (from ``metrics.json``).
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
from swarmrt.ports import free_ports
from swarmrt.residual import NO_CHECKPOINT
from swarmrt.run.report import EXIT_CODES
from swarmrt.runcontrol import SIM_PID_ENV
from swarmrt.security.launching import finish_security, start_router, stop_router
from swarmrt.security.pki import PkiError
from swarmrt.security.tls import SecureRun

log = logging.getLogger(__name__)
EXIT_HELP = (
    "exit codes: 0 verdict ok or degraded (formation RMSE above supervisor.degraded_formation_rmse_m), "
    "1 a child process failed, 2 bad config, 3 verdict safety_violation (separation below nmpc.d_min), "
    "4 verdict incomplete (aborted, ticks or final reports missing), 130 interrupted"
)
RUN_FILES = ("metrics.json", "ticks.csv", "trajectories_3d.png", "distances.png", "tracking.png")
"""What a run leaves in its folder; a new run in the same folder removes a previous run's first."""


@dataclass
class Child:
    name: str
    role: str
    proc: subprocess.Popen
    log: Path
    cmd: list[str] | None = None
    restarts: int = 0


@dataclass(frozen=True)
class Placement:
    """Where a child runs: the address it listens on (others connect to it there) and a command prefix that
    puts it in place, e.g. ``("ip", "netns", "exec", "lab-b")`` (the prefix must exec the command in the same
    process, so the parent-death check of :mod:`swarmrt.run._boot` still sees the launcher as its parent)."""

    host: str = "127.0.0.1"
    prefix: tuple[str, ...] = ()


def free_udp_range(n: int) -> int:
    """A port p with p .. p+n-1 all free for UDP on 127.0.0.1 now (the MAVLink endpoints of n UAVs)."""
    for _ in range(50):
        base = free_ports(1, udp=True)[0]
        if base + n > 65000:
            continue
        socks: list[socket.socket] = []
        try:
            for i in range(n):
                socks.append(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
                socks[-1].bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError(f"no range of {n} free UDP ports on 127.0.0.1")


def tail(path: Path, n: int = 25) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "<no log>"


class Launcher:
    """``log_level`` is passed to every child as ``--log-level`` (default: the level of this process's
    :func:`swarmrt.logs.setup`, INFO if none)."""

    def __init__(
        self,
        cfg: RunConfig,
        out: Path,
        quiet: bool = False,
        log_level: str | None = None,
        placement: dict[str, Placement] | None = None,
    ) -> None:
        self.cfg, self.out, self.quiet = cfg, Path(out), quiet
        self.log_level = log_level or logs.current_level()
        self.placement = dict(placement or {})  # child name -> Placement (default: loopback, no prefix)
        self.children: list[Child] = []
        self.ports: dict[str, int] = {}  # child name -> its listen port
        self.secure: SecureRun | None = None  # security.enabled: the router and each child's TLS config

    def _where(self, name: str) -> Placement:
        return self.placement.get(name, Placement())

    def _spawn(
        self,
        name: str,
        role: str,
        module: str,
        extra: list[str],
        port: int,
        earlier: list[str],
        cfg_path: Path,
    ) -> None:
        """Start child ``name`` listening on ``port`` and connecting to the children named in ``earlier``."""
        where = self._where(name)
        boot = [*where.prefix, sys.executable, "-m", "swarmrt.run._boot", str(os.getpid()), module]
        if self.secure is not None:  # a client of the TLS router with its own certificate: no listener
            cmd = [*boot, "--config", str(cfg_path), "--zenoh-config", str(self.secure.files[name])]
        else:
            cmd = [
                *boot,
                "--config",
                str(cfg_path),
                "--listen",
                f"tcp/{where.host}:{port}",
                "--no-autoconnect",
            ]
        for other in earlier if self.secure is None else []:
            cmd += ["--connect", f"tcp/{self._where(other).host}:{self.ports[other]}"]
        cmd += [*extra, "--log-level", self.log_level]
        self.ports[name] = port
        log_path = self.out / "logs" / f"{name}.log"
        proc = self._popen(cmd, log_path)
        self.children.append(Child(name, role, proc, log_path, cmd))
        log.debug("started %s (pid %d): %s", name, proc.pid, " ".join(cmd))

    def _popen(
        self, cmd: list[str], log_path: Path, env_extra: dict[str, str] | None = None
    ) -> subprocess.Popen:
        """Start ``cmd`` with stdout and stderr to ``log_path`` (truncated); a process started while the sim
        runs is told its pid (whose RunControl to obey)."""
        env = dict(os.environ, PYTHONUNBUFFERED="1", **(env_extra or {}))
        sim = next((c for c in self.children if c.role == "sim" and c.proc.poll() is None), None)
        if sim is not None:
            env[SIM_PID_ENV] = str(sim.proc.pid)
        else:
            env.pop(SIM_PID_ENV, None)
        with open(log_path, "wb") as fh:
            return subprocess.Popen(
                cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env
            )

    def start(self) -> None:
        cfg = self.cfg
        (self.out / "logs").mkdir(parents=True, exist_ok=True)
        old = [n for n in RUN_FILES if (self.out / n).exists()]
        if old:  # a restarted supervisor resumes a run folder; a new run must not
            log.warning("%s holds a previous run: replacing its %s", self.out, ", ".join(old))
            for n in old:
                (self.out / n).unlink()
        cfg_path = self.out / "config.yaml"
        atomic_write_text(cfg_path, dump_config(cfg))
        M = cfg.n_uav
        if cfg.security.enabled:
            sec = cfg.security
            self.secure = SecureRun(cfg.swarm, M, sec.pki_dir, sec.router_listen, self.out)
            self.children.append(
                Child("router", "router", *start_router(self, self.secure, sec.count_denied))
            )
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
        agents = [f"agent{i}" for i in range(M)]
        for i in range(M):
            self._spawn(
                agents[i],
                "agent",
                "agents",
                ["--id", str(i)],
                ports[2 + i],
                ["supervisor", *agents[:i]],
                cfg_path,
            )
        self._spawn("sim", "sim", "sim", [], ports[1], ["supervisor", *agents], cfg_path)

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

    def restart(self, c: Child) -> None:
        """Start crashed child ``c`` again with its command (its old log kept as ``<name>.log.<n>``)."""
        assert c.cmd is not None
        c.restarts += 1
        old = c.log.with_name(f"{c.log.name}.{c.restarts}")
        c.log.replace(old)
        c.proc = self._popen(c.cmd, c.log)
        log.warning("restarted %s (pid %d), restart %d of %d; its previous log is %s", c.name, c.proc.pid,
                    c.restarts, self.cfg.launch.max_restarts, old)  # fmt: skip

    def _may_restart(self, c: Child) -> bool:
        lc = self.cfg.launch
        return c.role == "agent" and lc.restart == "on-failure" and c.restarts < lc.max_restarts

    def wait(self) -> int:
        """0 when every child exits 0; 4 when the supervisor exits 4 (the run is incomplete, see its
        metrics.json); otherwise 1: the first failure is reported and the rest stopped. A crashed agent is
        restarted instead under ``launch.restart: on-failure`` (within ``launch.max_restarts``)."""
        pending: dict[str, float] = {}  # child name -> wall time it is due to restart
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
                elif rc == 4 and c.role == "supervisor":
                    log.warning("the supervisor reports an incomplete run (exit 4); stopping the others")
                    self.stop()
                    return 4
                elif rc != 0 and (c.name in pending or self._may_restart(c)):
                    if c.name not in pending:
                        log.error("%s (pid %d) exited with code %d; restarting it in %g s (last lines of %s:\n%s)",
                                  c.name, c.proc.pid, rc, self.cfg.launch.restart_delay_s, c.log, tail(c.log, 10))  # fmt: skip
                        pending[c.name] = time.monotonic() + self.cfg.launch.restart_delay_s
                    running += 1
                    if time.monotonic() >= pending[c.name]:
                        del pending[c.name]
                        self.restart(c)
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
            if self.secure is not None and running == 1 and self.children[0].proc.poll() is None:
                stop_router(self.children[0])  # everyone else exited 0: the router's work is done
                continue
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
        if launcher.secure is not None:
            finish_security(out, cfg.security.count_denied)
    except (RuntimeError, PkiError) as exc:  # the secure run's PKI (exit 2) or router (exit 1) failed
        print(f"swarmrt: {exc}", file=sys.stderr)
        launcher.stop()
        return 2 if isinstance(exc, PkiError) else 1
    except KeyboardInterrupt:
        log.warning("interrupted, stopping all processes")
        launcher.stop()
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
    return exit_code(rc, out)


def exit_code(rc: int, out: Path) -> int:
    """``swarmrt run``'s exit code from the launcher's ``rc`` and the verdict in ``out/metrics.json``
    (module docstring); prints the summary and the verdict's one-line reason."""
    m = _read_metrics(out)
    if m is not None and rc in (0, 4):
        _summary(out, m)
    if m is None or "verdict" not in m:
        print(f"swarmrt: verdict incomplete: no metrics.json with a verdict in {out}", file=sys.stderr)
        return 1 if rc == 1 else EXIT_CODES["incomplete"]
    v, why = m["verdict"], m.get("verdict_reason", "")
    if m.get("status") == "running":  # its last checkpoint: the supervisor did not get to write the end
        v, why = "incomplete", f"the supervisor died before the end of the run (run `swarmrt report {out}`)"
    print(f"swarmrt: verdict {v}: {why}", file=sys.stdout if v in ("ok", "degraded") else sys.stderr)
    return 1 if rc == 1 else EXIT_CODES.get(v, EXIT_CODES["incomplete"])


def _read_metrics(out: Path) -> dict | None:
    try:
        m = json.loads((out / "metrics.json").read_text())
    except (OSError, ValueError):
        log.warning("no readable metrics.json in %s", out)
        return None
    return m if isinstance(m, dict) else None


def _f(x, fmt: str, unit: str = "") -> str:
    """``x`` formatted, or ``n/a`` when the metric could not be computed (null in metrics.json)."""
    return f"{x:{fmt}}{unit}" if isinstance(x, (int, float)) else "n/a"


def _summary(out: Path, m: dict) -> None:
    lk = m.get("links", {})
    sent = sum(v["received"] for v in lk.values()) or 0
    drop = sum(v["dropped_injected"] for v in lk.values())
    print(
        f"swarmrt: formation RMSE {_f(m.get('formation_rmse_m'), '.4f', ' m')} | tracking RMSE "
        f"{_f(m.get('tracking_rmse_m'), '.4f', ' m')} | min separation {_f(m.get('min_separation_m'), '.3f', ' m')}"
        f" (d_min {m.get('d_min_m')} m) | injected loss {drop}/{sent} plans | deadline misses "
        f"{_f(m.get('deadline_miss_rate'), '.2%')} | wall {_f(m.get('wall_time_s'), '.1f', ' s')}"
    )
    print(
        f"swarmrt: results in {out}/ (metrics.json, ticks.csv, trajectories_3d.png, distances.png, tracking.png)"
    )


def _default_out(name: str) -> Path:
    return Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{name}"


def _cmd_run(args: argparse.Namespace) -> int:
    try:
        cfg = load_config(args.config, [*args.set, *_mcap_set(args)])
    except ConfigError as exc:
        print(f"swarmrt: config error: {exc}", file=sys.stderr)
        return 2
    return run(cfg, args.out or _default_out(Path(args.config).stem), getattr(args, "log_level", None))


def _cmd_demo(args: argparse.Namespace) -> int:
    try:
        cfg = load_config(None, [*args.set, *_mcap_set(args)], preset="demo")
    except ConfigError as exc:
        print(f"swarmrt: config error: {exc}", file=sys.stderr)
        return 2
    return run(cfg, args.out or _default_out("demo"), getattr(args, "log_level", None))


def _mcap_set(args: argparse.Namespace) -> list[str]:
    """``--no-mcap`` and ``--live [PORT]`` as the config overrides they stand for."""
    out = ["supervisor.mcap=false"] if getattr(args, "no_mcap", False) else []
    live = getattr(args, "live", None)
    return out + ([f"supervisor.live_port={live}"] if live is not None else [])


def _add_mcap_flag(p) -> None:
    p.add_argument("--no-mcap", action="store_true",
                   help="do not record run.mcap (same as --set supervisor.mcap=false)")  # fmt: skip
    p.add_argument("--live", nargs="?", type=int, const=8765, default=None, metavar="PORT",
                   help="serve the run live over the Foxglove WebSocket protocol on 127.0.0.1:PORT (default "
                   "8765; open it in Foxglove: ws://127.0.0.1:PORT)")  # fmt: skip


def add_run_parser(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run a config: sim + one process per UAV + supervisor",
        description="Spawn the sim, M agents and the supervisor as separate OS processes over "
        "zenoh on loopback, wait for them, and write the run folder.",
        epilog=EXIT_HELP,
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
    _add_mcap_flag(p)
    logs.add_argument(p, default=argparse.SUPPRESS)  # also passed on to every child
    p.set_defaults(func=_cmd_run)


def add_demo_parser(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="fly the default 3-UAV triangle (30 s, lockstep, 10%% loss, 50 ms delay)",
        description="3 UAVs in a triangle (d_ref 1.5 m) on a circle, 30 s of sim time in lockstep "
        "with 10%% loss and 50 ms delay on every UAV->UAV link; each UAV is its own "
        "process. Writes metrics.json, ticks.csv and plots.",
        epilog=EXIT_HELP,
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<time>-demo)")
    _add_mcap_flag(p)
    logs.add_argument(p, default=argparse.SUPPRESS)  # also passed on to every child
    p.set_defaults(func=_cmd_demo)
