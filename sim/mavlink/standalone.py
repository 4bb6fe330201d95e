"""``swarmrt sim --config RUN.yaml [--set k=v ...] --standalone``: the simulator alone, as MAVLink autopilots.

With ``vehicle.backend: mavlink`` the sim serves every UAV of the config's scenario as its own MAVLink
endpoint (:class:`sim.mavlink.fleet.Fleet`, flavour ``vehicle.flavour``) on the run's true dynamics: nominal
mass and gravity of ``nmpc``, ``sim.disturbances``, the vehicle limits of ``sim``, ``seed``. No agents, no
bus: the vehicles wait on the ground at their homes (``vehicle.origins``, default the scenario's start
positions at z = 0), disarmed, until a ground station or companion flies them. UAV i sends to
``127.0.0.1:(vehicle.remote_base + i)``. Runs until SIGINT / SIGTERM; then prints the per-UAV counters.
"""

from __future__ import annotations

import argparse
import json
import logging

from sim.limits import VehicleLimits
from sim.mavlink.fleet import Fleet
from swarmrt.config import ConfigError, RunConfig, load_config
from swarmrt.mavlink_codec import read_key
from swarmrt.procargs import Stop

log = logging.getLogger(__name__)


def fleet_for(cfg: RunConfig) -> Fleet:
    """The config's UAVs as MAVLink endpoints (see the module docstring; ``vehicle.companion_hosts``: UAV i
    sends to its agent's host instead, from all interfaces)."""
    v = cfg.vehicle
    sc = cfg.build_scenario()
    n = sc.n_uav
    if v.companion_hosts is not None and len(v.companion_hosts) != n:
        raise ValueError(f"vehicle.companion_hosts: {len(v.companion_hosts)} hosts for {n} UAVs")
    return Fleet(
        v.homes(sc.x0()),
        v.flavour,
        remotes=[(v.companion_hosts[i] if v.companion_hosts else "127.0.0.1", v.port(i)) for i in range(n)],
        bind_host="0.0.0.0" if v.companion_hosts else "127.0.0.1",
        bind_ports=[v.bind_base + i if v.bind_base else 0 for i in range(n)],
        sysids=[v.sysid_base + i for i in range(n)],
        mass=cfg.nmpc.mass,
        g0=cfg.nmpc.g0,
        dt=v.tick_s,
        disturbances=cfg.sim.disturbances,
        limits=VehicleLimits(cfg.sim.max_thrust_n, cfg.sim.max_tilt_deg),
        seed=cfg.seed,
        **({"origin": tuple(v.geo_origin)} if v.geo_origin is not None else {}),
        signing_keys=[read_key(v.key_file(i)) for i in range(n)] if v.signing_key_file else None,
    )


def add_sim_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim",
        help="the simulator process (swarmrt sim --config F --help); --standalone: as MAVLink autopilots",
        description=__doc__,
    )
    p.add_argument("--config", required=True, help="run config YAML")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    p.add_argument("--standalone", action="store_true", help="no agents, no bus: MAVLink endpoints only")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        cfg = load_config(args.config, args.set)
    except (ConfigError, ValueError) as exc:
        print(f"swarmrt sim: {exc}")
        return 2
    if not args.standalone or cfg.vehicle.backend != "mavlink":
        print("swarmrt sim: only --standalone with vehicle.backend: mavlink runs the sim alone")
        return 2
    stop = Stop()
    try:
        fleet = fleet_for(cfg)
    except (OSError, ValueError) as exc:
        print(f"swarmrt sim: {exc}")
        return 2
    with fleet:
        fleet.run(stop)
    stop.disarm()
    per_uav = [{"uav": ap.uav, **ap.counts} for ap in fleet.autopilots]
    print(json.dumps({"overruns": fleet.overruns, "per_uav": per_uav}), flush=True)
    return 0
