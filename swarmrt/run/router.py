"""Ground-station zenoh router: ``python -m swarmrt.run.router --zenoh-config deploy/zenoh/router.json5``.

A Python zenoh session opened in ``mode: "router"`` routes for the drones' client sessions (no ``zenohd``
is needed). The process declares the liveliness token ``keys.alive(swarm, "router", "router")`` so any
process can see that the router is up, logs one line (``swarmrt router up: ...``, on stderr like every log
line; ``--log-level``), and runs until SIGINT/SIGTERM, then closes the session and exits 0.

``--listen tcp/127.0.0.1:PORT`` (repeatable) opens a router on those endpoints without a file (tests); with
both, the file is the base and ``--listen`` replaces its ``listen/endpoints``.

zenoh's own log goes to stderr too (``$RUST_LOG``, default ``warn``): a refused TLS handshake is only there.

For ``swarmrt run`` with ``security.enabled`` the launcher starts this router first and reads its log
(:mod:`swarmrt.security.launching`, which loads no zenoh into the launcher).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from bus_schemas import keys
from swarmrt import logs
from swarmrt.bus import Bus, BusConfig, init_zenoh_log
from swarmrt.procargs import Stop

log = logging.getLogger("swarmrt.run.router")  # not __name__: it runs as __main__


def router_config(zenoh_config: str | None = None, listen: list[str] | None = None) -> BusConfig:
    """BusConfig of the router: the JSON5 file (mode taken from it) and/or explicit listen endpoints."""
    if zenoh_config is None and not listen:
        raise ValueError("give --zenoh-config FILE and/or --listen ENDPOINT")
    if zenoh_config is None:
        return BusConfig(mode="router", listen=list(listen or []), multicast_scouting=False)
    if listen:
        return BusConfig(config_file=zenoh_config, listen=list(listen))
    return BusConfig(config_file=zenoh_config)


def main(bus_cfg: BusConfig, swarm: str = "default", poll_s: float = 0.1) -> int:
    """Run the router until SIGINT/SIGTERM; returns the exit code (0)."""
    stop = Stop()
    token_key = keys.alive(swarm, "router", "router")
    with Bus(bus_cfg) as bus:
        token = bus.declare_token(token_key)
        where = bus_cfg.listen or [f"see {bus_cfg.config_file}"]
        log.info("swarmrt router up: swarm=%s listen=%s token=%s", swarm, ",".join(where), token_key)
        while not stop.requested:
            time.sleep(poll_s)
        token.undeclare()
    log.info("swarmrt router: stopped")
    return 0


def cli(argv: list[str] | None = None, prog: str = "python -m swarmrt.run.router") -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="The ground-station zenoh router: every process of a deployment is a client of it "
        "(deploy/zenoh/router.json5, or the TLS router config of `swarmrt deploy acl --router`). Runs until "
        "SIGINT/SIGTERM.",
    )
    parser.add_argument("--zenoh-config", default=None, help="router JSON5 (e.g. deploy/zenoh/router.json5)")
    parser.add_argument("--listen", action="append", default=[], help="endpoint, e.g. tcp/0.0.0.0:7447")
    parser.add_argument("--swarm", default="default", help="swarm id of the liveliness token")
    logs.add_argument(parser)
    ns = parser.parse_args(argv)
    logs.setup(ns.log_level, role="router")
    init_zenoh_log("warn")
    try:
        cfg = router_config(ns.zenoh_config, ns.listen)
        keys.swarm_prefix(ns.swarm)
    except ValueError as exc:
        parser.error(str(exc))
    return main(cfg, ns.swarm)


if __name__ == "__main__":
    sys.exit(cli())
