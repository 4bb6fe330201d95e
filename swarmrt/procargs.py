"""Command-line plumbing shared by the sim, agent and supervisor processes (argparse only under main)."""

from __future__ import annotations

import argparse
import ctypes
import signal
import sys
from dataclasses import dataclass

from swarmrt import logs
from swarmrt.bus import BusConfig
from swarmrt.config import ConfigError, RunConfig, load_config


@dataclass
class ProcessArgs:
    cfg: RunConfig
    bus: BusConfig


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="run config YAML (the launcher writes a resolved one)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    p.add_argument("--listen", default=None, help="zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--connect", action="append", default=[], help="zenoh endpoint to connect to (repeatable)")
    p.add_argument("--zenoh-config", default=None, help="zenoh JSON5 file (deployments; see deploy/zenoh)")
    p.add_argument("--no-autoconnect", action="store_true",
                   help="connect only to the --connect endpoints, not to peers learnt by gossip (the launcher "
                        "connects its processes to each other; swarmrt.bus.BusConfig.autoconnect)")  # fmt: skip
    logs.add_argument(p)


def resolve(args: argparse.Namespace, role: str = "") -> ProcessArgs:
    """Install logging (``--log-level``, lines tagged with ``role``), load the config (exit 2 with one line
    on stderr if it is bad) and build the bus config."""
    logs.setup(getattr(args, "log_level", "INFO"), role)
    try:
        cfg = load_config(args.config, args.set)
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    zcfg = args.zenoh_config or cfg.bus.zenoh_config
    if zcfg:
        bus = BusConfig(config_file=zcfg)
    else:
        bus = BusConfig(
            mode="peer",
            listen=[args.listen] if args.listen else [],
            connect=list(args.connect),
            multicast_scouting=False,
            autoconnect=not getattr(args, "no_autoconnect", False),
        )
    return ProcessArgs(cfg, bus)


def die_with_parent() -> None:
    """Linux: deliver SIGTERM to this process when its parent dies (no orphans if the launcher is killed).

    The launcher's children arm it before their first import (:mod:`swarmrt.run._boot`); calling it again
    here is harmless and covers processes started by hand or by a service manager."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


STOP_GRACE_S = 4.0
"""After SIGTERM/SIGINT a process has this long to leave its loop; then :class:`Stop` raises SystemExit,
which still unwinds ``with Bus(...)``. It is shorter than the launcher's 5 s before SIGKILL, and it ends a
process caught in a wait that does not look at the flag (e.g. start-up) when its parent died."""


class Stop:
    """SIGTERM/SIGINT set a flag that the loop checks, so ``with Bus(...)`` always closes the session.

    A process that has not exited ``grace_s`` after the first signal gets ``SystemExit(143)`` (SIGALRM);
    :meth:`disarm` cancels that once the loop has ended (e.g. while the supervisor writes its plots).
    """

    def __init__(self, grace_s: float | None = STOP_GRACE_S) -> None:
        self.requested = False
        self.grace_s = grace_s
        signal.signal(signal.SIGTERM, self._handler)
        signal.signal(signal.SIGINT, self._handler)

    def _handler(self, signum, frame) -> None:  # noqa: ARG002
        first = not self.requested
        self.requested = True
        if first and self.grace_s and hasattr(signal, "setitimer"):
            signal.signal(signal.SIGALRM, self._overdue)
            signal.setitimer(signal.ITIMER_REAL, self.grace_s)

    def _overdue(self, signum, frame) -> None:  # noqa: ARG002
        print(f"still running {self.grace_s:g} s after SIGTERM: exiting", file=sys.stderr, flush=True)
        raise SystemExit(143)

    def disarm(self) -> None:
        """Cancel the SystemExit that follows a signal (the loop has ended and is finishing up)."""
        if hasattr(signal, "setitimer"):
            signal.setitimer(signal.ITIMER_REAL, 0)
        self.grace_s = None
