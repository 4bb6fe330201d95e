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
        )
    return ProcessArgs(cfg, bus)


def die_with_parent() -> None:
    """Linux: deliver SIGTERM to this process when its parent dies (no orphans if the launcher is killed)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class Stop:
    """SIGTERM/SIGINT set a flag that the loop checks, so ``with Bus(...)`` always closes the session."""

    def __init__(self) -> None:
        self.requested = False
        signal.signal(signal.SIGTERM, self._handler)
        signal.signal(signal.SIGINT, self._handler)

    def _handler(self, signum, frame) -> None:  # noqa: ARG002
        self.requested = True
