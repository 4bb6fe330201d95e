"""``python -m agents --id 3 --config RUN.yaml [--drone-file drones.yaml] --listen ... --connect ...``: one UAV's
agent process (``swarmrt agent`` is the same)."""

from __future__ import annotations

import argparse
import logging
import sys

from agents.process import AgentProcess
from swarmrt import droneargs
from swarmrt.bus import Bus
from swarmrt.config.drones import DroneEntry
from swarmrt.configgate import EXIT_REFUSED, Announcement, ConfigRefused, check_against_reference
from swarmrt.procargs import ProcessArgs, Stop, add_common, die_with_parent, resolve

log = logging.getLogger("agents")  # not __name__: it runs as __main__


def main(pa: ProcessArgs, uav: int, drone: DroneEntry | None = None) -> int:
    stop = Stop()
    cfg = pa.cfg
    with Bus(pa.bus) as bus:
        conf = Announcement(bus, cfg, f"uav{uav}")
        try:  # before anything flies: a MAVLink vehicle takes off to its start in AgentProcess / for_run
            checked = check_against_reference(bus, conf, cfg.swarm, cfg.sim.startup_timeout_s, stop)
        except ConfigRefused:  # logged with the differing keys
            return EXIT_REFUSED
        if not checked and cfg.vehicle.backend == "mavlink":
            log.error("not taking off without the supervisor's config check: exiting (a unit restarts it)")
            conf.close()
            return 3
        vehicle = None
        if drone is not None and cfg.vehicle.backend == "mavlink" and (drone.mavlink or drone.origin):
            from agents.mavlink_run import for_run  # pymavlink only where it is used

            vehicle = for_run(bus, cfg, uav, url=drone.mavlink, home=drone.origin)
        return AgentProcess(uav, cfg, bus, vehicle=vehicle, conf=conf).run(stop)


def build_parser(prog: str = "python -m agents") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="One UAV's agent process: its DNMPC at the swarm's tick, flying its vehicle (the sim over "
        "the bus, or a MAVLink autopilot), exchanging plans with its neighbours. It checks its config "
        "fingerprint against the supervisor's before it declares itself ready and exits 5 if they differ.",
    )
    parser.add_argument("--id", type=int, required=True, help="UAV index in the scenario (0-based)")
    add_common(parser)
    droneargs.add_argument(parser)
    return parser


def cli(argv: list[str] | None = None, prog: str = "python -m agents") -> int:
    ns = build_parser(prog).parse_args(argv)
    pa, drone = droneargs.apply(resolve(ns, role=f"uav{ns.id}"), ns, ns.id)
    return main(pa, ns.id, drone)


if __name__ == "__main__":
    die_with_parent()
    sys.exit(cli())
