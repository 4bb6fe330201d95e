"""``--drone-file F``: an agent takes its bus and its vehicle link from its entry of the per-drone overlay.

Command-line flags win: ``--zenoh-config`` or ``--connect``/``--listen`` given explicitly keep their
meaning, and the entry's ``connect`` / ``zenoh_config`` is used only without them. A ``tls/`` endpoint makes
the agent a zenoh client with mTLS: its zenoh config (:func:`swarmrt.security.tls.client_config_files`) is
written, 0600, to ``$XDG_RUNTIME_DIR`` (else the temp folder) as ``swarmrt-uav-NN.json5`` and removed at exit.
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import sys
import tempfile
from pathlib import Path

from swarmrt.bus import BusConfig
from swarmrt.config import ConfigError
from swarmrt.config.drones import DroneEntry, DroneFile, load_drones
from swarmrt.fileio import atomic_write_text
from swarmrt.procargs import ProcessArgs
from swarmrt.security.tls import LEASE_MS, client_config_files


def add_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--drone-file",
        default=None,
        metavar="FILE",
        help="per-drone overlay (deploy/drones.yaml): this drone's zenoh endpoint, certificate, MAVLink URL "
        "and LOCAL_NED origin",
    )


def drone_bus(df: DroneFile, d: DroneEntry) -> BusConfig | None:
    """The bus of drone ``d``: its ``zenoh_config``, or a client of ``connect`` (mTLS on ``tls/``), or None."""
    if d.zenoh_config:
        return BusConfig(config_file=d.zenoh_config)
    if not d.connect:
        return None
    if not d.connect.startswith("tls/"):
        return BusConfig(mode="client", connect=[d.connect], multicast_scouting=False, lease_ms=LEASE_MS)
    ca, cert, key = df.tls_paths(d)
    for what, path in (("ca", ca), ("cert", cert), ("key", key)):
        if not Path(path).is_file():
            raise ConfigError(f"drones.{d.id}.{what}: no such file {path}")
    folder = Path(os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir())
    path = folder / f"swarmrt-uav-{d.id:02d}-{os.getpid()}.json5"
    atomic_write_text(path, json.dumps(client_config_files(ca, cert, key, d.connect), indent=2) + "\n")
    path.chmod(0o600)
    atexit.register(path.unlink, missing_ok=True)
    return BusConfig(config_file=str(path))


def apply(pa: ProcessArgs, ns: argparse.Namespace, uav: int) -> tuple[ProcessArgs, DroneEntry | None]:
    """``pa`` with the bus of UAV ``uav``'s entry (unless the command line chose one) and the entry; exit 2
    with one line on stderr if the file or the entry is bad."""
    if not getattr(ns, "drone_file", None):
        return pa, None
    try:
        df = load_drones(ns.drone_file)
        df.check_swarm(pa.cfg.swarm, pa.cfg.n_uav)
        d = df.entry(uav)
        explicit = ns.zenoh_config or ns.connect or ns.listen
        bus = None if explicit else drone_bus(df, d)
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    if bus is not None:
        pa = ProcessArgs(pa.cfg, bus)
    return pa, d
